#!/usr/bin/env python3
"""Tests of scripts/table1_stats.py: its statistics against published values, and a run over the
committed trial files. Run: python3 tests/scripts/table1_stats_test.py (standard library only)."""
import itertools
import json
import math
import os
import sys
import tempfile
import unittest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "scripts"))
import table1_stats as ts  # noqa: E402


class Wilson(unittest.TestCase):
    def test_newcombe_1998_single_proportions(self):
        # Newcombe, Stat Med 17:857 (1998), worked examples, method 3 (Wilson score, no continuity correction).
        for (k, n), (lo, hi) in [((81, 263), (0.2553, 0.3662)), ((15, 148), (0.0624, 0.1605)),
                                 ((0, 20), (0.0, 0.1611)), ((1, 29), (0.0061, 0.1718))]:
            got = ts.wilson(k, n)
            self.assertAlmostEqual(got[0], lo, places=4, msg=(k, n))
            self.assertAlmostEqual(got[1], hi, places=4, msg=(k, n))

    def test_bounds(self):
        self.assertEqual(ts.wilson(20, 20)[1], 1.0)
        self.assertEqual(ts.wilson(0, 20)[0], 0.0)


class Newcombe(unittest.TestCase):
    def test_newcombe_1998_differences(self):
        # Newcombe, Stat Med 17:873 (1998), worked examples, method 10 (hybrid score, no continuity correction).
        # (His 6/7 - 2/7 example is left out: its published limits were not at hand to check.)
        cases = [((56, 70, 48, 80), (0.0524, 0.3339)), ((9, 10, 3, 10), (0.1705, 0.8090)),
                 ((5, 56, 0, 29), (-0.0381, 0.1926)), ((0, 10, 0, 20), (-0.1611, 0.2775)),
                 ((0, 10, 0, 10), (-0.2775, 0.2775)), ((10, 10, 0, 20), (0.6791, 1.0)),
                 ((10, 10, 0, 10), (0.6075, 1.0))]
        for args, (lo, hi) in cases:
            d, l, h = ts.newcombe(*args)
            self.assertAlmostEqual(d, args[0] / args[1] - args[2] / args[3], places=12)
            self.assertAlmostEqual(l, lo, places=4, msg=args)
            self.assertAlmostEqual(h, hi, places=4, msg=args)

    def test_mover_of_one_difference_is_newcombe(self):
        self.assertEqual(ts.mover([(1, 13, 20), (-1, 4, 20)]), ts.newcombe(13, 20, 4, 20))


class Fisher(unittest.TestCase):
    def test_known_tables(self):
        # [[1, 9], [11, 3]]: the textbook example, two-sided p = 0.002759.
        self.assertAlmostEqual(ts.fisher_exact(1, 9, 11, 3), 0.002759, places=6)
        # Fisher's tea-tasting table [[3, 1], [1, 3]]: p = 0.4857 (R's ?fisher.test example), = 34/70.
        self.assertAlmostEqual(ts.fisher_exact(3, 1, 1, 3), 34 / 70, places=12)
        self.assertEqual(ts.fisher_exact(14, 6, 14, 6), 1.0)
        self.assertAlmostEqual(ts.fisher_exact(1, 9, 11, 3), ts.fisher_exact(11, 3, 1, 9), places=15)

    def test_against_a_direct_sum(self):
        # Two-sided p by summing every table with the same margins whose probability is no larger.
        def direct(a, b, c, d):
            r1, r2, c1, n = a + b, c + d, a + c, a + b + c + d
            prob = lambda x: math.comb(r1, x) * math.comb(r2, c1 - x) / math.comb(n, c1)
            obs = prob(a)
            return sum(prob(x) for x in range(max(0, c1 - r2), min(r1, c1) + 1) if prob(x) <= obs * (1 + 1e-7))
        for t in [(13, 7, 4, 16), (11, 9, 17, 3), (0, 20, 13, 7), (5, 0, 0, 5), (7, 3, 2, 8)]:
            self.assertAlmostEqual(ts.fisher_exact(*t), direct(*t), places=12, msg=t)


class Stratified(unittest.TestCase):
    def test_one_stratum_is_fisher(self):
        for t in [(13, 7, 4, 16), (11, 9, 17, 3), (1, 9, 11, 3)]:
            self.assertAlmostEqual(ts.stratified_exact([t]), ts.fisher_exact(*t), places=14)

    def test_against_enumeration(self):
        # Enumerate every pair of tables with the strata's margins; the statistic is a1 + a2.
        strata = [(3, 2, 1, 4), (2, 3, 4, 1), (5, 0, 2, 3)]
        dist = {}
        ranges = []
        for a, b, c, d in strata:
            r1, r2, c1, n = a + b, c + d, a + c, a + b + c + d
            ranges.append([(x, math.comb(r1, x) * math.comb(r2, c1 - x) / math.comb(n, c1))
                           for x in range(max(0, c1 - r2), min(r1, c1) + 1)])
        for combo in itertools.product(*ranges):
            s = sum(x for x, _ in combo)
            dist[s] = dist.get(s, 0.0) + math.prod(p for _, p in combo)
        obs = dist[sum(t[0] for t in strata)]
        expected = sum(p for p in dist.values() if p <= obs * (1 + 1e-7))
        self.assertAlmostEqual(ts.stratified_exact(strata), expected, places=12)


class Holm(unittest.TestCase):
    def test_step_down(self):
        # By hand: sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1 = 0.02, 0.03, 0.06, 0.04 -> monotone 0.06.
        for got, want in zip(ts.holm([0.01, 0.04, 0.03, 0.005]), [0.03, 0.06, 0.06, 0.02]):
            self.assertAlmostEqual(got, want, places=12)
        self.assertEqual(ts.holm([0.5, 0.9]), [1.0, 1.0])
        self.assertEqual(ts.holm([]), [])


class CommittedTrials(unittest.TestCase):
    RESULTS = os.path.join(ROOT, "docs", "results", "table1")

    def test_recounts_the_committed_cells(self):
        # The validation cells (the test placements' cells are counted in the next test).
        cells, rows = ts.build(self.RESULTS, placements="validation")
        self.assertEqual(cells[("pick_place", "code")].counts("place"), (13, 20))
        self.assertEqual(cells[("pick_place", "raw")].counts("place"), (4, 20))
        self.assertEqual(cells[("open_jar-human", "raw")].counts("open"), (17, 20))
        self.assertNotIn(("pick_place", "epoch16"), cells)  # raw/epoch16 is not a cell nor a seed
        self.assertEqual(len(cells[("pick_place", "raw")].runs), 1)
        row = next(r for r in rows if r["tasks"] == ["pick_place"] and r["other"] == "RISE")
        self.assertAlmostEqual(row["diff"], 0.45, places=12)
        self.assertAlmostEqual(row["p"], 0.009530, places=5)
        self.assertGreater(row["holm"], 0.05)  # the issue: not significant after Holm
        self.assertEqual(row["placements"], "validation")
        self.assertTrue(all(r["holm"] >= r["p"] for r in rows))
        md = ts.markdown(cells, rows)
        self.assertIn("| DQ-RISE | 1 (233) | 70% (14/20) [48–85%] | 65% (13/20) [43–82%] |", md)

    def test_recounts_the_committed_test_cells(self):
        cells, _ = ts.build(self.RESULTS, placements="test")
        c = cells[("pick_place", "code")]
        self.assertEqual(c.counts("place"), (28, 50))  # seed 233, test placements 300000-300049
        self.assertEqual(c.counts("grasp"), (37, 50))
        self.assertEqual(len(c.runs), 1)
        self.assertEqual(sorted(set(c.seeds)), list(range(300000, 300050)))

    def test_several_training_seeds_pool_and_spread(self):
        with tempfile.TemporaryDirectory() as d:
            for scheme, seeds in [("code", {"1": 3, "2": 5}), ("raw", {"1": 1, "2": 2})]:
                for s, wins in seeds.items():
                    t = os.path.join(d, "pick_place", scheme, f"seed_{s}", "eval", "trials", "P")
                    os.makedirs(t)
                    for i in range(5):
                        ok = i < wins
                        json.dump({"seed": 300000 + i, "phases": [{"phase": "grasp", "success": ok},
                                                                   {"phase": "place", "success": ok}]},
                                  open(os.path.join(t, f"trial_{i:03d}.json"), "w"))
            cells, rows = ts.build(d)
            c = cells[("pick_place", "code")]
            self.assertEqual(c.counts("place"), (8, 10))
            self.assertEqual(sorted(c.per_seed_rates("place")), [0.6, 1.0])
            self.assertEqual(rows[0]["ref_counts"], [(8, 10)])
            self.assertEqual(rows[0]["placements"], "test")
            self.assertIn("seeds: mean 80.0%, range 60%–100%", ts.markdown(cells, rows))
            # --placements validation drops them all.
            self.assertEqual(ts.build(d, "validation")[0], {})

    def test_cli_writes_markdown_and_csv(self):
        with tempfile.TemporaryDirectory() as d:
            md = os.path.join(d, "t.md")
            self.assertEqual(ts.main([self.RESULTS, "--md", md, "--csv", os.path.join(d, "t_")]), 0)
            self.assertIn("### Comparisons", open(md).read())
            lines = open(os.path.join(d, "t_comparisons.csv")).read().splitlines()
            self.assertTrue(lines[0].startswith("operator,tasks,phase"))
            self.assertGreater(len(lines), 1)


if __name__ == "__main__":
    unittest.main()
