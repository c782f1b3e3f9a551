#!/usr/bin/env python3
"""scripts/fixed_range_table.py on run folders whose depth ratios are known view by view."""
import json
import os
import subprocess
import sys
import tempfile
import unittest

try:
    import numpy as np
except ImportError as e:
    print(f"fixed_range_table_test: skipped, this Python lacks {e.name} (python3-numpy)")
    sys.exit(77)

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPT = os.path.join(ROOT, "scripts", "fixed_range_table.py")


def write_pfm(path, a):
    with open(path, "wb") as f:
        f.write(b"Pf\n%d %d\n-1.0\n" % (a.shape[1], a.shape[0]))
        f.write(np.flipud(a).astype("<f4").tobytes())


def make_run(folder, ratios, abs_rel, delta, coverage=1.0):
    """One view per ratio: estimate = ratio x 2 m at 8x4, ground truth 2 m at 16x8 (the
    table resamples it to the estimate's grid), its left column invalid (0)."""
    for sub in ("depth_est", "depth_gt"):
        os.makedirs(os.path.join(folder, "scene", sub), exist_ok=True)
    for i, r in enumerate(ratios):
        est = np.full((4, 8), 2.0 * r, np.float32)
        gt = np.full((8, 16), 2.0, np.float32)
        gt[:, :2] = 0
        est[0, 3] = np.nan  # not counted
        write_pfm(os.path.join(folder, "scene", "depth_est", f"{i:08d}.pfm"), est)
        write_pfm(os.path.join(folder, "scene", "depth_gt", f"{i:08d}.pfm"), gt)
    with open(os.path.join(folder, "eval.json"), "w") as f:
        json.dump({"depth": {"abs_rel": abs_rel, "delta_1.25": delta, "coverage": coverage}}, f)


class FixedRangeTableTest(unittest.TestCase):
    def test_cells_counts_and_mean(self):
        with tempfile.TemporaryDirectory() as out:
            make_run(os.path.join(out, "old", "room"), [1.0, 1.3, 0.7, 1.1], 0.2, 0.6)
            make_run(os.path.join(out, "old", "hall"), [1.0], 0.4, 0.5)
            make_run(os.path.join(out, "new", "room"), [1.0, 1.0, 1.25, 1.0], 0.1, 0.9, 0.95)
            make_run(os.path.join(out, "new", "hall"), [0.8], 0.2, 0.7)
            make_run(os.path.join(out, "old", "only_old"), [1.0], 0.9, 0.1)
            os.makedirs(os.path.join(out, "new", "only_old"))  # started, no eval.json yet
            text = subprocess.run([sys.executable, SCRIPT, out, "old", "new"], check=True,
                                  capture_output=True, text=True).stdout
        rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]]
                for line in text.splitlines() if line.startswith("| ")}
        self.assertEqual(rows["room"][0], "0.200 / 60.0 % / 100 %; far 1, near 1 of 4")
        self.assertEqual(rows["room"][1], "0.100 / 90.0 % / 95 %; far 1, near 0 of 4")
        self.assertEqual(rows["hall"][1], "0.200 / 70.0 % / 100 %; far 0, near 1 of 1")
        self.assertEqual(rows["only_old"][1], "-")
        # The mean over the sequences both have (room, hall): 0.3 and 0.15.
        self.assertEqual(rows["mean AbsRel (2 sequences)"], ["0.300", "0.150 (-50.0 %)"])

    def test_plot(self):
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            self.skipTest("no matplotlib")
        with tempfile.TemporaryDirectory() as out:
            make_run(os.path.join(out, "a", "room"), [1.0], 0.2, 0.6)
            make_run(os.path.join(out, "b", "room"), [1.0], 0.1, 0.9)
            png = os.path.join(out, "bars.png")
            subprocess.run([sys.executable, SCRIPT, out, "a", "b", "--plot", png], check=True,
                           capture_output=True)
            with open(png, "rb") as f:
                self.assertEqual(f.read(8), b"\x89PNG\r\n\x1a\n")

    def test_usage_without_labels(self):
        result = subprocess.run([sys.executable, SCRIPT, "somewhere"], capture_output=True,
                                text=True)
        self.assertNotEqual(result.returncode, 0)
        self.assertIn("fixed_range_table.py OUT LABEL", result.stderr)


if __name__ == "__main__":
    unittest.main()
