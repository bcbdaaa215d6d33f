#!/usr/bin/env python3
"""Assembles docs/results/sim-table1.md from the cells scripts/table1.sh wrote.

Usage: scripts/table1_assemble.py RESULTS_DIR OUT.md
Each cell is RESULTS_DIR/<task>/<scheme>/ with cell.json and eval/trials/<policy>/trial_*.json;
RESULTS_DIR/README.md (the findings, by hand) is appended after the tables.
Rows follow the paper's Table I (RISE, RISE-S, DQ-RISE-C, DQ-RISE w/o re-index, DQ-RISE);
a missing cell is shown as "not run". Success rates come with 95% Wilson intervals.
"""
import glob
import json
import math
import os
import sys

SCHEMES = [("raw", "RISE"), ("separate", "RISE-S"), ("classify", "DQ-RISE-C"),
           ("code_vq", "DQ-RISE w/o re-index"), ("code", "DQ-RISE")]
# (cell folder, phases, heading): "<task>-human" cells were collected with --operator human.
TASKS = [("pick_place", ["grasp", "place"], "pick_place (scripted operator: a clean hand)"),
         ("pick_place-human", ["grasp", "place"], "pick_place, human hand (`--operator human`)"),
         ("open_jar", ["hook", "open"], "open_jar (scripted operator)"),
         ("open_jar-human", ["hook", "open"], "open_jar, human hand (`--operator human`)")]


def wilson(k, n, z=1.959963984540054):
    if n == 0:
        return 0.0, 0.0
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def machine(m):
    cpu = m.get("cpu", "")
    flags = {True: ", AVX-512", False: ", no AVX-512"}.get(m.get("avx512"), "")
    threads = m.get("threads")
    if threads == "all cores":
        threads = m.get("cpus")
    return f"{m.get('cpus')} cores ({cpu}{flags})" + (f", {threads} thread(s)" if threads else "")


def cell_stats(cell_dir, phases):
    trials = sorted(glob.glob(os.path.join(cell_dir, "eval", "trials", "*", "trial_*.json")))
    if not trials:
        return None
    ok = {p: 0 for p in phases}
    for t in trials:
        j = json.load(open(t))
        for ph in j.get("phases", []):
            if ph.get("phase") in ok and ph.get("success"):
                ok[ph["phase"]] += 1
    return len(trials), ok


def main():
    results, out = sys.argv[1], sys.argv[2]
    lines = ["# Table I in simulation", "",
             "Success rates of the paper's action schemes (Table I of the DQ-RISE paper) on the simulated",
             "tasks, each policy evaluated over the same unseen placements. Built by",
             "`scripts/table1.sh --assemble` from the cells under `docs/results/table1/`; each cell is",
             "one `scripts/table1.sh --task T --scheme S` run (its `cell.json` has the commit, seeds,",
             "wall times and machine). 95% Wilson intervals in brackets.", ""]
    facts = []
    for task, phases, heading in TASKS:
        header = "| Scheme | " + " | ".join(f"{task}: {p}" for p in phases) + " | Avg. |"
        rows = [header, "|---|" + "---|" * (len(phases) + 1)]
        any_cell = False
        for scheme, name in SCHEMES:
            d = os.path.join(results, task, scheme)
            st = cell_stats(d, phases) if os.path.isdir(d) else None
            if st is None:
                rows.append(f"| {name} | " + " | ".join("not run" for _ in phases) + " | |")
                continue
            any_cell = True
            n, ok = st
            cells, rates = [], []
            for p in phases:
                lo, hi = wilson(ok[p], n)
                rates.append(ok[p] / n)
                cells.append(f"{100 * ok[p] / n:.0f}% ({ok[p]}/{n}) [{100 * lo:.0f}–{100 * hi:.0f}%]")
            rows.append(f"| {name} | " + " | ".join(cells) + f" | {100 * sum(rates) / len(rates):.1f}% |")
            cj = os.path.join(d, "cell.json")
            if os.path.exists(cj):
                c = json.load(open(cj))
                s = c.get("seconds", {})
                facts.append(f"| {task} | {name} | `{c.get('commit', '')[:10]}`{' (dirty)' if c.get('tree_dirty') else ''} | "
                             f"{s.get('train')} s | {s.get('evaluate')} s | {machine(c.get('machine', {}))} | `{c.get('command')}` |")
        if not any_cell and task.endswith("-human"):
            continue  # the human-hand variants appear once they have a cell
        lines.append(f"## {heading}")
        lines.append("")
        lines += rows if any_cell else [f"No cell of {task} has been run yet."]
        lines.append("")
    if facts:
        lines += ["## Runs", "", "| Task | Scheme | Commit | Train | Evaluate | Machine | Command |",
                  "|---|---|---|---|---|---|---|"] + facts + [""]
    # What the numbers mean (written by hand, kept beside the cells): RESULTS_DIR/README.md.
    notes = os.path.join(results, "README.md")
    if os.path.exists(notes):
        lines += [open(notes).read().rstrip(), ""]
    open(out, "w").write("\n".join(lines))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
