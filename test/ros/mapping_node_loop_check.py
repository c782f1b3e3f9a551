#!/usr/bin/env python3
"""rostest checker of the mapping node under a looped bag (test/ros/mapping_node_loop.test).

Plays the bag with `rosbag play --clock --loop`: /clock jumps back at every new pass. Checks
that depth keeps coming in every pass (stamps of the later passes repeat those of the first),
that the node counts no flood of frames as out of order or without pose, and that it is still
alive and answering services at the end.

Runs with Debian's /usr/bin/python3 (rospy, rosbag); waits use wall-clock time.
"""
import os
import signal
import subprocess
import threading
import time
import unittest

import rosbag
import rospy
import rostest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image
from std_srvs.srv import Trigger

from adaptive_mvs.msg import AdaptationStatus

PKG = 'adaptive_mvs'


def wait_until(predicate, timeout, period=0.1):
    end = time.time() + timeout
    while time.time() < end and not rospy.is_shutdown():
        if predicate():
            return True
        time.sleep(period)
    return predicate()


class LoopedBagTest(unittest.TestCase):
    def setUp(self):
        self.lock = threading.Lock()
        self.node = rospy.get_param('~node', '/adaptive_mvs')
        self.bag_path = rospy.get_param('~bag')
        self.rate = float(rospy.get_param('~rate', 0.5))
        self.passes = int(rospy.get_param('~passes', 3))
        with rosbag.Bag(self.bag_path) as bag:
            self.bag_frames = bag.get_message_count(topic_filters=['/camera/image_raw'])
        self.clock_jumps = 0
        self.last_clock = None
        self.depth = []  # (pass, stamp in ns) of every depth map
        self.status = None
        rospy.Subscriber('/clock', Clock, self.on_clock, queue_size=1000)
        rospy.Subscriber(self.node + '/depth', Image, self.on_depth, queue_size=100)
        rospy.Subscriber(self.node + '/adaptation', AdaptationStatus, self.on_status,
                         queue_size=10)
        rospy.wait_for_service(self.node + '/save_map', timeout=60)
        time.sleep(1.0)

    def on_clock(self, msg):
        with self.lock:
            t = msg.clock.to_nsec()
            if self.last_clock is not None and t < self.last_clock:
                self.clock_jumps += 1
            self.last_clock = t

    def on_depth(self, msg):
        with self.lock:
            self.depth.append((self.clock_jumps, msg.header.stamp.to_nsec()))

    def on_status(self, msg):
        with self.lock:
            self.status = msg

    def passes_with_depth(self):
        with self.lock:
            return len(set(p for p, _ in self.depth))

    def test_every_pass_of_a_looped_bag_gives_depth(self):
        player = subprocess.Popen(['rosbag', 'play', '--clock', '--loop', '-q', '--delay=1',
                                   '--rate=' + str(self.rate), self.bag_path],
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  preexec_fn=os.setsid)
        try:
            # Depth in `passes` passes: the first and at least passes - 1 after a jump back.
            ok = wait_until(lambda: self.passes_with_depth() >= self.passes, 180, period=0.5)
        finally:
            os.killpg(player.pid, signal.SIGINT)
            player.wait(timeout=20)
        with self.lock:
            depth = list(self.depth)
            jumps = self.clock_jumps
            status = self.status
        per_pass = {}
        for p, stamp in depth:
            per_pass.setdefault(p, []).append(stamp)
        summary = ', '.join('pass %d: %d depth maps' % (p, len(s))
                            for p, s in sorted(per_pass.items()))
        rospy.loginfo('mapping_node_loop_check: %d clock jumps back; %s', jumps, summary)
        self.assertTrue(ok, 'depth in only %d of %d passes (%d clock jumps back): %s'
                        % (len(per_pass), self.passes, jumps, summary))
        self.assertGreaterEqual(jumps, self.passes - 1)
        # A later pass repeats the stamps of the first: its depth is for frames stamped no
        # later than the first pass's last one.
        later = [s for p, stamps in per_pass.items() if p > 0 for s in stamps]
        self.assertTrue(later and min(later) <= max(per_pass[min(per_pass)]), summary)
        # Frames of the later passes were mapped, not dropped: out-of-order and pose-less
        # frames stay a small part of everything received.
        self.assertIsNotNone(status)
        self.assertGreater(status.frames_received, self.bag_frames)
        self.assertLess(status.frames_without_pose + status.frames_rejected,
                        status.frames_received / 2, str(status))
        # And the node still answers.
        res = rospy.ServiceProxy(self.node + '/save_map', Trigger)()
        self.assertTrue(res.success or 'no points yet' in res.message, res.message)


if __name__ == '__main__':
    rospy.init_node('mapping_node_loop_check')
    rostest.rosrun(PKG, 'mapping_node_loop', LoopedBagTest)
