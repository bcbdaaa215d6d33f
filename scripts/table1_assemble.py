#!/usr/bin/env python3
"""Assembles docs/results/sim-table1.md from the cells scripts/table1.sh wrote.

Usage: scripts/table1_assemble.py RESULTS_DIR OUT.md
Each cell is RESULTS_DIR/<task>/<scheme>/ with cell.json, train_provenance.json, eval/provenance.json
and eval/trials/<policy>/trial_*.json (or seed_<S>/eval/trials/... per training seed). The tables and
comparisons are scripts/table1_stats.py's (from the trial files alone), one section for the test
placements (seed >= 300000) and one for the validation placements (100000-299999) when cells have
them; the Runs table lists each cell's training and evaluation binaries from its provenance files. The
sections' tables are also written as CSV beside OUT.md (OUT-<placements>-cells.csv and
OUT-<placements>-comparisons.csv).
RESULTS_DIR/PREFACE.md (by hand: protocol, caveats) goes before the tables and RESULTS_DIR/README.md
(the findings, by hand) after them.
"""
import json
import os
import sys

SCHEMES = [("raw", "RISE"), ("separate", "RISE-S"), ("classify", "DQ-RISE-C"),
           ("code_vq", "DQ-RISE w/o re-index"), ("code", "DQ-RISE")]

def machine(m):
    cpu = m.get("cpu", "")
    flags = {True: ", AVX-512", False: ", no AVX-512"}.get(m.get("avx512"), "")
    threads = m.get("threads")
    if threads == "all cores":
        threads = m.get("cpus")
    return f"{m.get('cpus')} cores ({cpu}{flags})" + (f", {threads} thread(s)" if threads else "")


def first_line(path, key="build"):
    """The binary's describe line ("dq 0.1.0 (<git describe>[-dirty])") from a provenance file."""
    try:
        return json.load(open(path)).get(key, "").splitlines()[0]
    except (OSError, ValueError, IndexError):
        return ""


def inputs(path):
    try:
        return {i.get("role"): i.get("sha256", "") for i in json.load(open(path)).get("inputs", [])}
    except (OSError, ValueError):
        return {}


def binary(describe):
    """`dq 0.1.0 (abc1234-dirty)` -> `abc1234-dirty`, the binary's own describe string."""
    return describe.rsplit("(", 1)[-1].rstrip(")") if "(" in describe else (describe or "not recorded")


def like_for_like(results):
    """Per task: whether its cells share one training binary, one evaluation binary and one dataset,
    and which binaries were built from a dirty tree (from the provenance files)."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import table1_stats
    out = ["**Like for like?** From the provenance files: a task's cells should share one dataset and "
           "one clean binary (the quantizers are listed in the table above).", ""]
    for task in sorted(os.listdir(results), key=table1_stats.task_key):
        seen = {"training binary": {}, "evaluation binary": {}, "dataset": {}}
        plural = {"training binary": "training binaries", "evaluation binary": "evaluation binaries",
                  "dataset": "datasets"}
        dirty, cells = [], 0
        for scheme, name in SCHEMES:
            d = os.path.join(results, task, scheme)
            tp, ep = os.path.join(d, "train_provenance.json"), os.path.join(d, "eval", "provenance.json")
            if not os.path.exists(tp):
                continue
            tb, eb = binary(first_line(tp)), binary(first_line(ep))
            cells += 1
            for key, val in (("training binary", tb), ("evaluation binary", eb),
                             ("dataset", inputs(tp).get("dataset", "")[:8] or "not recorded")):
                seen[key].setdefault(val, []).append(name)
            dirty += [f"{name} ({b})" for b in {tb, eb} if b.endswith("-dirty")]
        if cells < 2:
            continue  # nothing to compare
        parts = []
        for key, vals in seen.items():
            if len(vals) == 1:
                parts.append(f"one {key} (`{next(iter(vals))}`)")
            else:
                parts.append(f"{len(vals)} {plural[key]} (" + "; ".join(
                    f"`{v}`: {', '.join(n)}" for v, n in vals.items()) + ")")
        if dirty:
            parts.append("built from a dirty tree: " + ", ".join(sorted(dirty)))
        out.append(f"- `{task}`: " + "; ".join(parts) + ".")
    return out


def main():
    results, out = sys.argv[1], sys.argv[2]
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import table1_stats
    lines = ["# Table I in simulation", "",
             "Success rates of the paper's action schemes (Table I of the DQ-RISE paper) on the simulated",
             "tasks. Built by `scripts/table1.sh --assemble` from the cells under `docs/results/table1/`:",
             "the tables and comparisons by `scripts/table1_stats.py` from the cells' trial files alone,",
             "the Runs table from each cell's `train_provenance.json` and `eval/provenance.json` (the",
             "binaries' own describe strings, `-dirty` when built from a tree with uncommitted changes) and",
             "`cell.json` (wall times, machine). 95% Wilson intervals in brackets.", ""]
    preface = os.path.join(results, "PREFACE.md")
    if os.path.exists(preface):
        lines += [open(preface).read().rstrip(), ""]
    sections = [("test", "Test placements (seeds from 300000; nothing was tuned on them)"),
                ("validation", "Old results: validation placements (seeds 100000–100019, the placements the "
                               "sim recipe was tuned on), one training seed per cell")]
    for which, heading in sections:
        cells, rows = table1_stats.build(results, which)
        if not cells:
            continue
        if which == "validation" and any(len(c.runs) > 1 for c in cells.values()):
            heading = heading.replace(", one training seed per cell", "")
        prefix = os.path.splitext(out)[0] + f"-{which}-"
        table1_stats.write_csv(prefix, cells, rows)
        lines += [f"## {heading}", "",
                  f"`scripts/table1_stats.py {results} --placements {which}`; the comparisons' Holm "
                  "correction runs over this section's comparisons. As CSV: "
                  f"`{os.path.basename(prefix)}cells.csv`, `{os.path.basename(prefix)}comparisons.csv`.", "",
                  table1_stats.markdown(cells, rows), ""]
    facts = []
    for task in sorted(os.listdir(results), key=table1_stats.task_key):
        for scheme, name in SCHEMES:
            d = os.path.join(results, task, scheme)
            cj = os.path.join(d, "cell.json")
            if not os.path.exists(cj):
                continue
            c = json.load(open(cj))
            s = c.get("seconds", {})
            tp, ep = os.path.join(d, "train_provenance.json"), os.path.join(d, "eval", "provenance.json")
            tb, eb = binary(first_line(tp)), binary(first_line(ep))
            ins = inputs(tp)
            data = ins.get("dataset", "")[:8] or "—"
            quant = ins.get("quantizer", "")[:8] or "—"
            facts.append(f"| {task} | {name} | `{tb}` | `{eb}` | `{data}` | `{quant}` | "
                         f"{s.get('train')} s | {s.get('evaluate')} s | {machine(c.get('machine', {}))} | `{c.get('command')}` |")
    if facts:
        lines += ["## Runs", "",
                  "Binaries as their own `dq --version` recorded them in the provenance files (not the",
                  "checkout's HEAD); dataset and quantizer: the first 8 hex digits of the SHA-256 that",
                  "`dq train` recorded for its inputs (a `code_vq` cell's quantizer folder is re-indexed in VQ",
                  "order, so its digest differs from the `code` cell's even for one k-means model).", "",
                  "| Task | Scheme | Training binary | Evaluation binary | Dataset | Quantizer | Train | Evaluate | Machine | Command |",
                  "|---|---|---|---|---|---|---|---|---|---|"] + facts + [""]
        lines += like_for_like(results) + [""]
    # What the numbers mean (written by hand, kept beside the cells): RESULTS_DIR/README.md.
    notes = os.path.join(results, "README.md")
    if os.path.exists(notes):
        lines += [open(notes).read().rstrip(), ""]
    open(out, "w").write("\n".join(lines))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
