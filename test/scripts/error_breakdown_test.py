#!/usr/bin/env python3
"""scripts/error_breakdown.py on a run folder whose error is known pixel by pixel."""
import os
import subprocess
import sys
import tempfile
import unittest

try:
    import matplotlib  # noqa: F401  (the script draws with it and reads PNGs with it)
    import numpy as np
except ImportError as e:
    print(f"error_breakdown_test: skipped, this Python lacks {e.name} (python3-numpy, "
          f"python3-matplotlib)")
    sys.exit(77)

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPT = os.path.join(ROOT, "scripts", "error_breakdown.py")
CSV_HEAD = ("keyframe,stamp,frame_id,neighbours,inference_ms,weights_version,adaptation_steps,"
            "loss,loss_running,accepted,rejected,rollbacks,holdout_error_serving,"
            "holdout_error_candidate,map_kept_pixels,map_voxels,gt_pixels,coverage,abs_rel,mae,"
            "rmse,delta_125,depth_min,depth_max,depth_range,parallax_deg,scene_depth,withheld\n")


def write_pfm(path, a):
    with open(path, "wb") as f:
        f.write(b"Pf\n%d %d\n-1.0\n" % (a.shape[1], a.shape[0]))
        f.write(np.flipud(a).astype("<f4").tobytes())


def make_run(folder, keyframes, error_columns=3, withheld=()):
    """16x8 depth grid, true depth 2 m; a 32x16 image, flat on its left half, a 0/255
    checkerboard on its right half. Depth is 2 * (1 + 0.2) in the first `error_columns` columns."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for sub in ("depth", "depth_gt", "images"):
        os.makedirs(os.path.join(folder, sub), exist_ok=True)
    img = np.full((16, 32), 0.5)
    img[:, 16:] = (np.indices((16, 16)).sum(axis=0) % 2).astype(float)
    rows = []
    for k in keyframes:
        gt = np.full((8, 16), 2.0)
        d = gt.copy()
        d[:, :error_columns] = 2.4
        if k in withheld:
            d[:] = np.nan
        name = f"{k:06d}"
        write_pfm(os.path.join(folder, "depth", name + ".pfm"), d)
        write_pfm(os.path.join(folder, "depth_gt", name + ".pfm"), gt)
        plt.imsave(os.path.join(folder, "images", name + ".png"), img, cmap="gray", vmin=0,
                   vmax=1)
        score = "" if k in withheld else f"{0.2 * error_columns / 16:.6f}"
        rows.append(f"{k},{k},cam,2,1,0,0,0,0,0,0,0,0,0,0,0,128,{0 if k in withheld else 1},"
                    f"{score},,,,0.5,8,scene,5,2,{'no parallax' if k in withheld else ''}\n")
    with open(os.path.join(folder, "keyframes.csv"), "w") as f:
        f.write(CSV_HEAD + "".join(rows))


def run(*args):
    return subprocess.run([sys.executable, SCRIPT, *args], capture_output=True, text=True)


class ErrorBreakdownTest(unittest.TestCase):
    def test_pools_the_error_by_texture_and_depth(self):
        with tempfile.TemporaryDirectory() as tmp:
            a = os.path.join(tmp, "a")
            make_run(a, [1, 2, 3, 4])
            r = run(a, "--labels", "A")
            self.assertEqual(r.returncode, 0, r.stderr)
            # 3 of 16 columns at 20 %: 0.0375 over all 4 x 128 pixels.
            self.assertIn("A: AbsRel 0.0375 over 512 pixels of 4 keyframes", r.stdout)
            lines = r.stdout.splitlines()
            flat = next(l for l in lines if l.strip().startswith("0-4 grey"))
            # Cells 0..4 see no step within 2 cells; the 3 wrong columns are among them, so the
            # band holds all of the error at 0.2 * 3 / 5.
            self.assertIn("0.1200", flat)
            self.assertTrue(flat.rstrip().endswith("100.0 %"), flat)
            textured = next(l for l in lines if l.strip().startswith(">= 64 grey"))
            self.assertIn("0.0000", textured)
            depth = next(l for l in lines if l.strip().startswith("2-3 m"))
            self.assertIn("100.0 %", depth)
            self.assertIn("0.0375", depth)

    def test_halves_count_withheld_keyframes_and_a_second_run_shows_the_change(self):
        with tempfile.TemporaryDirectory() as tmp:
            a, b = os.path.join(tmp, "a"), os.path.join(tmp, "b")
            make_run(a, [1, 2, 3, 4], withheld=(1,))
            make_run(b, [1, 2, 3, 4], error_columns=1, withheld=(1,))
            # The first half is keyframes 1 and 2 (1 withheld), as summary.json counts halves.
            r = run(a, b, "--half", "first", "--labels", "A", "B", "--plot",
                    os.path.join(tmp, "p.png"), "--keyframes", "2")
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertIn("A: AbsRel 0.0375 over 128 pixels of 2 keyframes (first)", r.stdout)
            self.assertIn("B: AbsRel 0.0125 over 128 pixels of 2 keyframes (first)", r.stdout)
            flat = next(l for l in r.stdout.splitlines() if l.strip().startswith("0-4 grey"))
            self.assertIn("(-66.7 %)", flat)  # 0.12 -> 0.04
            self.assertTrue(os.path.getsize(os.path.join(tmp, "p.png")) > 1000)

    def test_a_run_without_images_takes_those_of_another_run_over_the_same_bag(self):
        with tempfile.TemporaryDirectory() as tmp:
            a, b = os.path.join(tmp, "a"), os.path.join(tmp, "b")
            make_run(a, [1, 2])
            make_run(b, [1, 2], error_columns=1)
            os.rename(os.path.join(b, "images"), os.path.join(tmp, "b_images"))
            r = run(a, b)
            self.assertNotEqual(r.returncode, 0)
            self.assertIn("has no images/", r.stderr)
            self.assertIn("--images", r.stderr)
            r = run(a, b, "--images", os.path.join(a, "images"), "--labels", "A", "B")
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertIn("B: AbsRel 0.0125 over 256 pixels of 2 keyframes", r.stdout)

    def test_a_run_without_ground_truth_files_is_refused_with_the_reason(self):
        with tempfile.TemporaryDirectory() as tmp:
            a = os.path.join(tmp, "a")
            make_run(a, [1, 2])
            os.rename(os.path.join(a, "depth_gt"), os.path.join(a, "gt_elsewhere"))
            r = run(a)
            self.assertNotEqual(r.returncode, 0)
            self.assertIn("no depth_gt/", r.stderr)
            os.rename(os.path.join(a, "gt_elsewhere"), os.path.join(a, "depth_gt"))
            os.remove(os.path.join(a, "keyframes.csv"))
            r = run(a)
            self.assertNotEqual(r.returncode, 0)
            self.assertIn("cannot read", r.stderr)
            r = run(a, a, "--labels", "only-one")
            self.assertNotEqual(r.returncode, 0)
            self.assertIn("2 runs but 1 labels", r.stderr)


if __name__ == "__main__":
    unittest.main()
