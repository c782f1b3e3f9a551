#!/usr/bin/env python3
"""rostest checker of launch/demo.launch (test/ros/demo.test): waits until the demo recorder
has written metrics.json, then checks every file the demo promises: the map (a PLY with
points), the weights, the strip and the adaptation plot (PNG), the per-keyframe and adaptation
CSVs, and that the depth error against the bag's ground truth is small."""
import csv
import json
import os
import time
import unittest

import rospy
import rostest

PKG = 'adaptive_mvs'


def ply_vertices(path):
    with open(path, 'rb') as f:
        for line in f:
            words = line.split()
            if words[:2] == [b'element', b'vertex']:
                return int(words[2])
            if words and words[0] == b'end_header':
                break
    return 0


class DemoCheck(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node('demo_check')
        cls.out = rospy.get_param('~out')
        cls.max_abs_rel = float(rospy.get_param('~max_abs_rel', 0.15))
        path = os.path.join(cls.out, 'metrics.json')
        # Only a metrics.json written by this run counts: the output folder may hold an
        # earlier run's files.
        start = time.time()
        end = start + 180

        def fresh():
            return os.path.isfile(path) and os.path.getmtime(path) >= start - 1.0
        while time.time() < end and not fresh():
            time.sleep(0.5)
        if not fresh():
            raise AssertionError('the demo recorder wrote no new %s within 180 s '
                                 '(see its log and the node\'s)' % path)
        with open(path) as f:
            cls.metrics = json.load(f)

    def test_depth_against_ground_truth(self):
        m = self.metrics
        print('demo: %d depth maps, AbsRel %.3f, %.2f keyframes/s' % (
            m['depth_maps'], m['mean']['abs_rel'], m['keyframes_per_s']))
        self.assertGreaterEqual(m['depth_maps'], 5)
        self.assertLess(m['mean']['abs_rel'], self.max_abs_rel)
        self.assertTrue(m['adaptation_enabled'])
        self.assertGreater(m['node']['steps'], 0)

    def test_files(self):
        f = self.metrics['files']
        self.assertGreater(ply_vertices(f['map']), 100)
        self.assertGreater(os.path.getsize(f['weights']), 100000)
        for key in ('strip', 'adaptation_plot'):
            with open(f[key], 'rb') as png:
                self.assertEqual(png.read(8), b'\x89PNG\r\n\x1a\n', f[key])
        with open(f['keyframes_csv']) as c:
            rows = list(csv.DictReader(c))
        self.assertEqual(len(rows), self.metrics['depth_maps'])
        self.assertTrue(all(float(r['abs_rel']) >= 0 for r in rows))
        with open(f['adaptation_csv']) as c:
            status = list(csv.DictReader(c))
        self.assertGreater(len(status), 0)
        self.assertGreater(max(int(r['steps']) for r in status), 0)


if __name__ == '__main__':
    rostest.rosrun(PKG, 'demo', DemoCheck)
