#!/usr/bin/env python3
"""scripts/adaptation_table.py on adapt-bag summaries whose figures are known."""
import json
import os
import subprocess
import sys
import tempfile
import unittest

try:
    import matplotlib  # noqa: F401  (the script draws with it)
except ImportError as e:
    print(f"adaptation_table_test: skipped, this Python lacks {e.name} (python3-matplotlib)")
    sys.exit(77)

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPT = os.path.join(ROOT, "scripts", "adaptation_table.py")


def summary(second_half, overall, final=None):
    s = {"prequential": {"second_half": {"abs_rel": second_half}},
         "depth_metrics": {"abs_rel": overall}}
    if final is not None:
        s["final_weights"] = {"depth_metrics": {"abs_rel": final}}
    return s


def write(root, config, seq, s):
    os.makedirs(os.path.join(root, config, seq))
    with open(os.path.join(root, config, seq, "summary.json"), "w") as f:
        json.dump(s, f)


class AdaptationTableTest(unittest.TestCase):
    def test_changes_against_no_adaptation_and_the_oracles_share(self):
        with tempfile.TemporaryDirectory() as d:
            write(d, "off", "a", summary(0.20, 0.25))
            write(d, "on", "a", summary(0.19, 0.24, final=0.245))
            write(d, "oracle", "a", summary(0.21, 0.23, final=0.24))
            out = os.path.join(d, "bars.png")
            r = subprocess.run([sys.executable, SCRIPT, d, "--configs", "off", "on", "oracle",
                                "--seqs", "a", "b", "--oracle", "oracle", "-o", out],
                               capture_output=True, text=True)
            self.assertEqual(r.returncode, 0, r.stderr)
            # 0.19 / 0.20 - 1 = -5 %; the saved weights 0.245 / 0.25 - 1 = -2 %.
            self.assertIn("| on | 0.1900 (-5.0 %) | 0.2450 (-2.0 %) |", r.stdout)
            self.assertIn("| oracle | 0.2100 (+5.0 %) | 0.2400 (-4.0 %) |", r.stdout)
            # -2 % of the oracle's -4 %: half; the missing sequence b is n/a.
            self.assertIn("on: a 50 %, b n/a", r.stdout)
            self.assertTrue(os.path.getsize(out) > 1000)

    def test_no_baseline_is_an_error(self):
        with tempfile.TemporaryDirectory() as d:
            r = subprocess.run([sys.executable, SCRIPT, d, "--configs", "off", "on", "--seqs", "a"],
                               capture_output=True, text=True)
            self.assertNotEqual(r.returncode, 0)
            self.assertIn("no run without adaptation", r.stderr)


if __name__ == "__main__":
    unittest.main()
