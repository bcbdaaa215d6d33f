#!/usr/bin/env python3
"""Table I and its comparisons from the trial files alone.

Usage: scripts/table1_stats.py RESULTS_DIR [--md OUT.md] [--csv PREFIX] [--placements SET]

RESULTS_DIR holds one folder per task key (pick_place, open_jar, open_jar-human, ...) and in it one
folder per scheme (raw = RISE, separate = RISE-S, classify = DQ-RISE-C, code_vq = DQ-RISE w/o
re-index, code = DQ-RISE). A scheme folder is one cell. Its trials are read from

    <cell>/eval/trials/<policy>/trial_*.json            one training seed, or
    <cell>/seed_<S>/eval/trials/<policy>/trial_*.json   one folder per training seed S

(nothing else under the cell is read as a trial: e.g. pick_place/raw/epoch16/ is another
checkpoint's evaluation). Each trial JSON has "seed" (the placement) and "phases" ([{"phase",
"success"}], in the task's order). The only other file read is <cell>/cell.json, for the training
seed's label when a cell has a single unnamed seed.

Per cell and phase: successes/trials with the Wilson 95% interval; with several training seeds the
pooled trials plus the mean and range of the per-seed rates. Per comparison, DQ-RISE against each
other scheme on the task's final phase (the task's success, the paper's "overall success rate"):
the difference with its 95% interval (Newcombe's hybrid score method, from the two Wilson
intervals) and Fisher's exact two-sided p; averaged over the tasks of one operator on which both
schemes have a cell: the difference of the mean success rates, its interval by the same
square-and-add of Wilson limits (MOVER; Newcombe's method when there is one task) and the exact
stratified conditional test (the tasks as strata; Fisher's test when there is one task). Holm's
step-down correction runs over every comparison printed (the table's family).

--placements validation|test|all keeps only the trials whose placement seed is in the validation
set (100000-299999: seeds 100000-100019 are what the sim recipe was tuned on) or the test set
(>= 300000: nothing tuned on them); default all (and every cell says which set its trials are).
Standard library only.
"""
import argparse
import csv
import glob
import json
import math
import os
import sys
from fractions import Fraction

Z95 = 1.959963984540054  # the 0.975 quantile of the standard normal

SCHEMES = [("raw", "RISE"), ("separate", "RISE-S"), ("classify", "DQ-RISE-C"),
           ("code_vq", "DQ-RISE w/o re-index"), ("code", "DQ-RISE")]
REFERENCE = "code"
# The paper's Table I order (Pull Tissue, Open Jar, Collect Toy = pick_place, Pour Rice, Open Oven,
# Toast Bread); other tasks after these, by name.
TASK_ORDER = ["pull_tissue", "open_jar", "pick_place", "pour", "open_oven", "toast_bread"]
OPERATORS = ("human", "gesture")  # "<task>-<operator>" keys; plain keys are the scripted operator
VALIDATION_START, TEST_START = 100000, 300000


# ---- statistics --------------------------------------------------------------------------------

def wilson(k, n, z=Z95):
    """Wilson score interval for k successes in n trials (Wilson 1927; Newcombe 1998, method 3)."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def mover(terms, z=Z95):
    """Interval for sum(c_i * p_i) of independent proportions from their Wilson intervals
    (method of variance estimates recovery, Zou & Donner 2008). terms: [(c, k, n)].
    With terms [(1, k1, n1), (-1, k2, n2)] this is Newcombe's hybrid score interval for p1 - p2
    (Newcombe 1998, method 10)."""
    est, lo2, hi2 = 0.0, 0.0, 0.0
    for c, k, n in terms:
        p = k / n
        l, u = wilson(k, n, z)
        a, b = sorted((c * l, c * u))
        est += c * p
        lo2 += (c * p - a) ** 2
        hi2 += (b - c * p) ** 2
    return est, est - math.sqrt(lo2), est + math.sqrt(hi2)


def newcombe(k1, n1, k2, n2, z=Z95):
    """p1 - p2 and its 95% interval, Newcombe's hybrid score method (from the two Wilson intervals)."""
    return mover([(1, k1, n1), (-1, k2, n2)], z)


def _hypergeometric_weights(a_plus_b, c_plus_d, a_plus_c):
    """Integer weights w(x) = C(r1, x) C(r2, c1 - x) of the first cell x of a 2x2 table with fixed
    margins (their sum is C(N, c1)); returns (lowest x, [w(lo), ..., w(hi)])."""
    r1, r2, c1 = a_plus_b, c_plus_d, a_plus_c
    lo, hi = max(0, c1 - r2), min(r1, c1)
    return lo, [math.comb(r1, x) * math.comb(r2, c1 - x) for x in range(lo, hi + 1)]


def _two_sided(weights, observed_index, rel_err=Fraction(1) + Fraction(1, 10 ** 7)):
    """Sum of the probabilities no larger than the observed one's (times 1 + 1e-7, as R's
    fisher.test and mantelhaen.test do), computed exactly."""
    obs = weights[observed_index] * rel_err
    return float(Fraction(sum(w for w in weights if w <= obs), sum(weights)))


def fisher_exact(a, b, c, d):
    """Fisher's exact test of the 2x2 table [[a, b], [c, d]], two-sided, exact integer arithmetic."""
    lo, w = _hypergeometric_weights(a + b, c + d, a + c)
    return _two_sided(w, a - lo)


def stratified_exact(tables):
    """Exact conditional test of independence over strata (tables [[a, b], [c, d]]), two-sided: the
    distribution of sum(a) given every stratum's margins is the convolution of the strata's
    hypergeometric distributions (exact integers). One stratum: Fisher's exact test."""
    lo, dist = 0, [1]
    obs = 0
    for a, b, c, d in tables:
        l, w = _hypergeometric_weights(a + b, c + d, a + c)
        conv = [0] * (len(dist) + len(w) - 1)
        for i, x in enumerate(dist):
            if x:
                for j, y in enumerate(w):
                    conv[i + j] += x * y
        lo, dist, obs = lo + l, conv, obs + a
    return _two_sided(dist, obs - lo)


def holm(pvalues):
    """Holm's step-down adjusted p-values, in the input's order (R's p.adjust(p, "holm"))."""
    m = len(pvalues)
    order = sorted(range(m), key=lambda i: pvalues[i])
    out, running = [0.0] * m, 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * pvalues[i]))
        out[i] = running
    return out


# ---- the trial files ---------------------------------------------------------------------------

def placement_set(seeds):
    if not seeds:
        return "none"
    if min(seeds) >= TEST_START:
        return "test"
    if min(seeds) >= VALIDATION_START and max(seeds) < TEST_START:
        return "validation"
    return "mixed"


def seed_range(seeds):
    s = sorted(set(seeds))
    if not s:
        return ""
    if s == list(range(s[0], s[-1] + 1)):
        return f"{s[0]}–{s[-1]}" if len(s) > 1 else f"{s[0]}"
    return ", ".join(map(str, s))


def read_trials(paths, keep):
    """[(placement seed, {phase: success})] and the phase order, from trial JSON files."""
    trials, phases = [], []
    for p in sorted(paths):
        j = json.load(open(p))
        seed = j.get("seed")
        if seed is None or not keep(seed):
            continue
        ok = {}
        for ph in j.get("phases", []):
            name = ph.get("phase")
            if name not in phases:
                phases.append(name)
            ok[name] = bool(ph.get("success"))
        trials.append((seed, ok))
    return trials, phases


def load_cell(cell_dir, keep):
    """{training seed label: trials} of one cell, and its phase order; None without trials."""
    runs = {}
    phases = []
    single = glob.glob(os.path.join(cell_dir, "eval", "trials", "*", "trial_*.json"))
    if single:
        label = "?"
        cj = os.path.join(cell_dir, "cell.json")
        if os.path.exists(cj):
            label = str(json.load(open(cj)).get("train_seed", "?"))
        runs[label], phases = read_trials(single, keep)
    for sd in sorted(glob.glob(os.path.join(cell_dir, "seed_*"))):
        files = glob.glob(os.path.join(sd, "eval", "trials", "*", "trial_*.json"))
        if files:
            t, ph = read_trials(files, keep)
            label = os.path.basename(sd)[len("seed_"):]
            if label in runs:  # the cell's own eval/ has the same training seed: keep both apart
                label += " (seed_ folder)"
            runs[label] = t
            phases += [p for p in ph if p not in phases]
    runs = {k: v for k, v in runs.items() if v}
    return (runs, phases) if runs else None


class Cell:
    def __init__(self, task, scheme, runs, phases):
        self.task, self.scheme, self.runs, self.phases = task, scheme, runs, phases
        self.name = dict(SCHEMES).get(scheme, scheme)
        self.seeds = [s for t in runs.values() for s, _ in t]  # placement seeds, every trial

    def counts(self, phase, run=None):
        trials = self.runs[run] if run is not None else [t for r in self.runs.values() for t in r]
        return sum(1 for _, ok in trials if ok.get(phase)), len(trials)

    def per_seed_rates(self, phase):
        return [k / n for k, n in (self.counts(phase, r) for r in self.runs)]


def find_cells(results, keep):
    cells = {}
    for task_dir in sorted(glob.glob(os.path.join(results, "*"))):
        if not os.path.isdir(task_dir):
            continue
        task = os.path.basename(task_dir)
        for scheme_dir in sorted(glob.glob(os.path.join(task_dir, "*"))):
            got = load_cell(scheme_dir, keep) if os.path.isdir(scheme_dir) else None
            if got:
                cells[(task, os.path.basename(scheme_dir))] = Cell(task, os.path.basename(scheme_dir), *got)
    return cells


def base_of(task):
    return task[: -len(operator_of(task)) - 1] if operator_of(task) != "scripted" else task


def task_key(task):
    """Scripted tasks first, in the paper's order, then each other operator's."""
    b = base_of(task)
    return (operator_of(task) != "scripted", operator_of(task),
            TASK_ORDER.index(b) if b in TASK_ORDER else len(TASK_ORDER), b)


def operator_of(task):
    tail = task.rsplit("-", 1)
    return tail[1] if len(tail) == 2 and tail[1] in OPERATORS else "scripted"


# ---- the comparisons ---------------------------------------------------------------------------

def comparisons(cells):
    """DQ-RISE vs each other scheme: per task (final phase), then averaged over an operator's tasks."""
    rows = []
    tasks = sorted({t for t, _ in cells}, key=task_key)
    for task in tasks:
        ref = cells.get((task, REFERENCE))
        if ref is None:
            continue
        for scheme, name in SCHEMES:
            other = cells.get((task, scheme))
            if scheme == REFERENCE or other is None:
                continue
            phase = ref.phases[-1]
            if other.phases[-1] != phase:
                raise SystemExit(f"table1_stats: {task}: the final phases differ ({phase} vs {other.phases[-1]})")
            k1, n1 = ref.counts(phase)
            k2, n2 = other.counts(phase)
            d, lo, hi = newcombe(k1, n1, k2, n2)
            rows.append({"operator": operator_of(task), "tasks": [task], "phase": phase, "other": name,
                         "ref_counts": [(k1, n1)], "other_counts": [(k2, n2)],
                         "ref_rate": k1 / n1, "other_rate": k2 / n2, "diff": d, "lo": lo, "hi": hi,
                         "p": fisher_exact(k1, n1 - k1, k2, n2 - k2), "test": "Fisher",
                         "same_placements": sorted(ref.seeds) == sorted(other.seeds) or
                                            sorted(set(ref.seeds)) == sorted(set(other.seeds)),
                         "placements": placement_set(ref.seeds + other.seeds),
                         "ref_seeds": len(ref.runs), "other_seeds": len(other.runs)})
    for op in sorted({r["operator"] for r in rows}, key=lambda o: (o != "scripted", o)):
        for _, name in SCHEMES:
            per = [r for r in rows if r["operator"] == op and r["other"] == name and len(r["tasks"]) == 1]
            if len(per) < 2:
                continue
            T = len(per)
            terms, tables = [], []
            for r in per:
                (k1, n1), (k2, n2) = r["ref_counts"][0], r["other_counts"][0]
                terms += [(1 / T, k1, n1), (-1 / T, k2, n2)]
                tables.append((k1, n1 - k1, k2, n2 - k2))
            d, lo, hi = mover(terms)
            rows.append({"operator": op, "tasks": [r["tasks"][0] for r in per], "phase": "final",
                         "other": name, "ref_counts": [r["ref_counts"][0] for r in per],
                         "other_counts": [r["other_counts"][0] for r in per],
                         "ref_rate": sum(r["ref_rate"] for r in per) / T,
                         "other_rate": sum(r["other_rate"] for r in per) / T,
                         "diff": d, "lo": lo, "hi": hi, "p": stratified_exact(tables), "test": "stratified exact",
                         "same_placements": all(r["same_placements"] for r in per),
                         "placements": "/".join(sorted({r["placements"] for r in per})),
                         "ref_seeds": min(r["ref_seeds"] for r in per),
                         "other_seeds": min(r["other_seeds"] for r in per)})
    for r, p in zip(rows, holm([r["p"] for r in rows])):
        r["holm"] = p
    return rows


# ---- output ------------------------------------------------------------------------------------

def pct(x):
    return f"{100 * x:.0f}%"


def pct1(x):
    return f"{100 * x:.1f}%"


def pts(x):
    return f"{100 * x:+.1f}".replace("-", "−")


def fmt_p(p):
    if p >= 0.9995:
        return "1"
    if p >= 0.001:
        return f"{p:.2g}"
    return f"{p:.1e}"


def cell_text(cell, phase):
    k, n = cell.counts(phase)
    lo, hi = wilson(k, n)
    s = f"{pct(k / n)} ({k}/{n}) [{100 * lo:.0f}–{100 * hi:.0f}%]"
    if len(cell.runs) > 1:
        rates = cell.per_seed_rates(phase)
        s += f"; seeds: mean {pct1(sum(rates) / len(rates))}, range {pct(min(rates))}–{pct(max(rates))}"
    return s


def markdown(cells, rows):
    out = []
    tasks = sorted({t for t, _ in cells}, key=task_key)
    for task in tasks:
        here = [cells[(task, s)] for s, _ in SCHEMES if (task, s) in cells]
        phases = []
        for c in here:
            phases += [p for p in c.phases if p not in phases]
        seeds = [s for c in here for s in c.seeds]
        out += [f"### {task} (operator: {operator_of(task)}; placements {seed_range(seeds)}, "
                f"{placement_set(seeds)})", "",
                "| Scheme | Training seeds | " + " | ".join(phases) + " |",
                "|---|---|" + "---|" * len(phases)]
        for scheme, name in SCHEMES:
            c = cells.get((task, scheme))
            if c is None:
                out.append(f"| {name} | not run | " + " | ".join("" for _ in phases) + " |")
                continue
            cols = [cell_text(c, p) if p in c.phases else "—" for p in phases]
            out.append(f"| {name} | {len(c.runs)} ({', '.join(c.runs)}) | " + " | ".join(cols) + " |")
        out.append("")
    if rows:
        out += [f"### Comparisons: DQ-RISE against each scheme (Holm over these {len(rows)})", "",
                "| Operator | Task (phase) | Against | DQ-RISE | Other | Difference [95% CI] | p (two-sided) | Holm p |",
                "|---|---|---|---|---|---|---|---|"]
        for r in rows:
            if len(r["tasks"]) == 1:
                where = f"{r['tasks'][0]} ({r['phase']})"
                a = "{}/{}".format(*r["ref_counts"][0])
                b = "{}/{}".format(*r["other_counts"][0])
                test = ""
            else:
                where = "mean of " + ", ".join(r["tasks"]) + " (final phases)"
                a = pct1(r["ref_rate"]) + " (" + ", ".join("{}/{}".format(*x) for x in r["ref_counts"]) + ")"
                b = pct1(r["other_rate"]) + " (" + ", ".join("{}/{}".format(*x) for x in r["other_counts"]) + ")"
                test = " (stratified)"
            note = "" if r["same_placements"] else " (placements differ)"
            out.append(f"| {r['operator']} | {where}{note} | {r['other']} | {a} | {b} | "
                       f"{pts(r['diff'])} [{pts(r['lo'])}, {pts(r['hi'])}] points | "
                       f"{fmt_p(r['p'])}{test} | {fmt_p(r['holm'])} |")
        out += ["",
                "Difference: DQ-RISE minus the other scheme, in percentage points, with Newcombe's hybrid "
                "score interval (the average over tasks: the same square-and-add of the Wilson limits). "
                "p: Fisher's exact test, two-sided; for the average, the exact conditional test "
                "stratified by task. Holm: Holm's step-down correction over every row of this table. "
                "With several training seeds the counts are the pooled trials, which ignores the "
                "seed-to-seed spread (shown per cell above).", ""]
    return "\n".join(out)


def write_csv(prefix, cells, rows):
    with open(prefix + "cells.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["task", "operator", "scheme", "name", "phase", "training_seeds", "successes", "trials",
                    "rate", "wilson_lo", "wilson_hi", "seed_mean", "seed_min", "seed_max",
                    "placements", "placement_set"])
        for (task, scheme), c in sorted(cells.items()):
            for ph in c.phases:
                k, n = c.counts(ph)
                lo, hi = wilson(k, n)
                rates = c.per_seed_rates(ph)
                w.writerow([task, operator_of(task), scheme, c.name, ph, " ".join(c.runs), k, n,
                            f"{k / n:.4f}", f"{lo:.4f}", f"{hi:.4f}", f"{sum(rates) / len(rates):.4f}",
                            f"{min(rates):.4f}", f"{max(rates):.4f}", seed_range(c.seeds),
                            placement_set(c.seeds)])
    with open(prefix + "comparisons.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["operator", "tasks", "phase", "reference", "other", "reference_counts", "other_counts",
                    "reference_rate", "other_rate", "difference", "ci_lo", "ci_hi", "test", "p", "holm_p",
                    "same_placements", "placement_set"])
        for r in rows:
            w.writerow([r["operator"], " ".join(r["tasks"]), r["phase"], "DQ-RISE", r["other"],
                        " ".join("{}/{}".format(*x) for x in r["ref_counts"]),
                        " ".join("{}/{}".format(*x) for x in r["other_counts"]),
                        f"{r['ref_rate']:.4f}", f"{r['other_rate']:.4f}", f"{r['diff']:.4f}",
                        f"{r['lo']:.4f}", f"{r['hi']:.4f}", r["test"], f"{r['p']:.6g}", f"{r['holm']:.6g}",
                        r["same_placements"], r["placements"]])


def build(results, placements="all"):
    keep = {"all": lambda s: True,
            "validation": lambda s: VALIDATION_START <= s < TEST_START,
            "test": lambda s: s >= TEST_START}[placements]
    cells = find_cells(results, keep)
    return cells, comparisons(cells)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("results", help="the cells' folder (docs/results/table1)")
    ap.add_argument("--md", help="write the Markdown here (default: stdout)")
    ap.add_argument("--csv", metavar="PREFIX", help="also write PREFIXcells.csv and PREFIXcomparisons.csv")
    ap.add_argument("--placements", choices=["all", "validation", "test"], default="all")
    a = ap.parse_args(argv)
    cells, rows = build(a.results, a.placements)
    if not cells:
        print(f"table1_stats: no cells with trials under {a.results}", file=sys.stderr)
        return 1
    md = markdown(cells, rows)
    if a.md:
        open(a.md, "w").write(md + "\n")
    else:
        print(md)
    if a.csv:
        write_csv(a.csv, cells, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
