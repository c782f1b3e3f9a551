#!/usr/bin/env python3
"""scripts/plot_inner_rates.py on an inner_rates.csv whose rates are known."""
import os
import subprocess
import sys
import tempfile
import unittest

try:
    import matplotlib  # noqa: F401  (the script draws with it)
except ImportError as e:
    print(f"plot_inner_rates_test: skipped, this Python lacks {e.name} (python3-matplotlib)")
    sys.exit(77)

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPT = os.path.join(ROOT, "scripts", "plot_inner_rates.py")
HEADER = ("step,feature.conv0.conv.weight,feature.conv1.conv.weight,"
          "cost_regularization.prob.weight,confidence.conv0.weight\n")


def run(folder, *extra):
    return subprocess.run([sys.executable, SCRIPT, folder, *extra], capture_output=True,
                          text=True)


class PlotInnerRatesTest(unittest.TestCase):
    def test_medians_per_part_of_the_last_row_and_a_picture(self):
        with tempfile.TemporaryDirectory() as d:
            with open(os.path.join(d, "inner_rates.csv"), "w") as f:
                f.write(HEADER)
                f.write("10,1e-4,1e-4,1e-4,1e-4\n")
                f.write("20,2e-4,4e-4,5e-5,1e-3\n")
                f.write("20,3e-4,5e-4,6e-5,2e-3\n")  # a step repeated by a resume: the last wins
                f.write("30,1e-4,1e-4\n")  # a row cut off by a kill
            out = os.path.join(d, "rates.png")
            r = run(d, "-o", out, "--print")
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertIn("step 20: 4 tensors, rates 6e-05 .. 0.002", r.stdout)
            self.assertIn("feature net: 2 tensors, median 0.0004, range 0.0003 .. 0.0005",
                          r.stdout)
            self.assertIn("cost regularisation: 1 tensors, median 6e-05", r.stdout)
            self.assertIn("confidence net (C_tau): 1 tensors, median 0.002", r.stdout)
            self.assertGreater(os.path.getsize(out), 1000)

    def test_bad_files_say_what_is_wrong(self):
        with tempfile.TemporaryDirectory() as d:
            r = run(d)
            self.assertNotEqual(r.returncode, 0)
            self.assertIn("--meta-learn-rates true", r.stderr)
            path = os.path.join(d, "inner_rates.csv")
            with open(path, "w") as f:
                f.write("loss,a\n1,2\n")
            r = run(d)
            self.assertNotEqual(r.returncode, 0)
            self.assertIn("not an inner_rates.csv", r.stderr)
            with open(path, "w") as f:
                f.write(HEADER + "10,1e-4,-1,1e-4,1e-4\n")
            r = run(d)
            self.assertNotEqual(r.returncode, 0)
            self.assertIn(":2: a rate that is not a positive number", r.stderr)


if __name__ == "__main__":
    unittest.main()
