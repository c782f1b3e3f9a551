#!/usr/bin/env python3
"""Faults against a running mapping node (rostest, real master, wall clock).

The frames of a bag made by `amvs make-bag` are published again with fresh stamps, camera
frame images, camera_info and tf as a camera driver and a localisation would, with faults mixed
in: camera_info with zero or mismatched K or size, zero-size and short images, a padded stride,
NaN and non-unit tf, time going backwards, tf arriving late and out of order, a burst at 10x
the camera rate, a pose that jumps by 100 m (a relocalisation), saving the map before anything was fused (an earlier map must stay), and saving the weights
on a full disk (the node runs under a file-size limit).
Expected every time: no crash, the fault counted on ~adaptation and /diagnostics with a reason,
and depth still published afterwards."""
import copy
import os
import shutil
import sys
import time
import unittest

import rospy
import rostest
from adaptive_mvs.msg import AdaptationStatus
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Log
from sensor_msgs.msg import Image
from std_srvs.srv import Trigger
from tf2_msgs.msg import TFMessage

# The topic recorder and the wait of the mapping node's main test (same folder).
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mapping_node_check import Recorder, camera_publishers, load_frames, wait_until  # noqa: E402

PKG = 'adaptive_mvs'
NODE = '/adaptive_mvs'


class MappingNodeFaultsTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node('mapping_node_faults_check')
        bag = rospy.get_param('~bag')
        cls.weights_path = rospy.get_param('~weights_path')
        cls.map_path = rospy.get_param('~map_path')
        # What a full disk must not destroy: a complete weights file from an earlier save.
        os.makedirs(os.path.dirname(cls.weights_path), exist_ok=True)
        for name in os.listdir(os.path.dirname(cls.weights_path)):
            os.remove(os.path.join(os.path.dirname(cls.weights_path), name))
        shutil.copyfile(rospy.get_param('~default_model'), cls.weights_path)
        # [image, camera_info, transform world -> camera_link] per posed frame.
        cls.frames, static = load_frames(bag)
        assert len(cls.frames) >= 12, 'the bag has too few posed frames'
        cls.image_pub, cls.info_pub, cls.tf_pub, cls.tf_static_pub = camera_publishers(static)
        cls.status = Recorder(NODE + '/adaptation', AdaptationStatus)
        cls.depth = Recorder(NODE + '/depth', Image)
        cls.diagnostics = Recorder('/diagnostics', DiagnosticArray)
        cls.rosout = Recorder('/rosout', Log)
        rospy.wait_for_service(NODE + '/save_weights', timeout=120)
        cls.save_weights = rospy.ServiceProxy(NODE + '/save_weights', Trigger)
        cls.save_map = rospy.ServiceProxy(NODE + '/save_map', Trigger)
        assert wait_until(lambda: cls.image_pub.get_num_connections() > 0 and
                          cls.info_pub.get_num_connections() > 0, 30), 'node not subscribed'
        cls.next = 0  # index of the next bag frame
        cls.stamp = rospy.Time.now()

    # -- publishing ------------------------------------------------------------------------
    def frame(self, advance=True):
        """The next bag frame as (image, info, transform) copies; stamps are left to send()."""
        cls = type(self)
        f = cls.frames[cls.next % len(cls.frames)]
        if advance:
            cls.next += 1
        return copy.deepcopy(f[0]), copy.deepcopy(f[1]), copy.deepcopy(f[2])

    def new_stamp(self, dt=0.5):
        cls = type(self)
        cls.stamp = max(cls.stamp + rospy.Duration(dt), rospy.Time.now())
        return cls.stamp

    def send(self, image, info, transform, stamp, tf_first=True, tf_delay=0.0, pause=0.25):
        image.header.stamp = info.header.stamp = stamp
        if transform is not None:
            transform.header.stamp = stamp
        if tf_first and transform is not None:
            self.tf_pub.publish(TFMessage(transforms=[transform]))
        self.image_pub.publish(image)
        self.info_pub.publish(info)
        if not tf_first and transform is not None:
            time.sleep(tf_delay)
            self.tf_pub.publish(TFMessage(transforms=[transform]))
        time.sleep(pause)  # a camera's pace: image and camera_info pair up by stamp

    def send_good(self, n, pause=0.5):
        for _ in range(n):
            img, info, tr = self.frame()
            self.send(img, info, tr, self.new_stamp(), pause=pause)

    def counters(self):
        self.assertTrue(wait_until(lambda: self.status.last() is not None, 30), 'no ~adaptation')
        time.sleep(0.6)  # a status newer than what was just sent (~status_publish_rate 4 Hz)
        return self.status.last()

    def diagnostic(self, suffix, key=None):
        for array in reversed(self.diagnostics.all()):
            for st in array.status:
                if st.name.endswith(suffix):
                    return st if key is None else {kv.key: kv.value for kv in st.values}.get(key)
        return None

    def diagnostic_messages(self, suffix, since=0):
        # Every message of the statuses named ...suffix in the arrays from index `since` on:
        # a period's problems are reported in that period's array only, and the next one may
        # already have replaced it when a test looks.
        return [st.message for array in self.diagnostics.all()[since:] for st in array.status
                if st.name.endswith(suffix)]

    def assert_still_publishing(self):
        before = self.depth.count()
        self.send_good(6)
        self.assertTrue(wait_until(lambda: self.depth.count() > before, 60),
                        'no depth published after the fault')

    # -- tests (in name order) ----------------------------------------------------------------
    def test_00_saving_the_map_before_any_keyframe_keeps_the_earlier_map(self):
        # A map saved by an earlier run of the node; this one has fused nothing yet.
        earlier = b'ply\nformat binary_little_endian 1.0\nelement vertex 0\nend_header\n'
        with open(self.map_path, 'wb') as f:
            f.write(earlier)
        res = self.save_map()
        self.assertFalse(res.success, res.message)
        self.assertIn('no points yet', res.message)
        self.assertIn(self.map_path, res.message)
        with open(self.map_path, 'rb') as f:
            self.assertEqual(f.read(), earlier, 'the earlier map was replaced by an empty one')

    def test_01_good_frames_give_depth(self):
        self.send_good(8)
        self.assertTrue(wait_until(lambda: self.depth.count() > 0, 90), 'no depth published')

    def test_02_bad_camera_info_is_refused_and_counted(self):
        before = self.counters()
        diagnostics_before = len(self.diagnostics.all())
        img, info, tr = self.frame()
        info.K = [0.0] * 9
        self.send(img, info, tr, self.new_stamp())
        img, info, tr = self.frame()
        info.width, info.height = 100, 100  # another aspect ratio than the 160x128 image
        self.send(img, info, tr, self.new_stamp())
        self.assertTrue(wait_until(
            lambda: self.status.last().frames_rejected >= before.frames_rejected + 2, 10),
            'bad camera_info not counted: %s' % self.status.last())
        self.assertTrue(wait_until(
            lambda: any('refused' in m
                        for m in self.diagnostic_messages(': input', diagnostics_before)), 5),
            'no reason on /diagnostics: %s' % self.diagnostic_messages(': input',
                                                                       diagnostics_before))
        self.assert_still_publishing()

    def test_03_bad_images_are_refused_and_a_padded_stride_is_used(self):
        before = self.counters()
        img, info, tr = self.frame()
        img.width = img.height = 0
        img.step = 0
        img.data = b''
        self.send(img, info, tr, self.new_stamp())
        img, info, tr = self.frame()
        img.data = img.data[:len(img.data) // 2]  # shorter than step x height
        self.send(img, info, tr, self.new_stamp())
        img, info, tr = self.frame()
        rows = [img.data[r * img.step:(r + 1) * img.step] + bytes(8) for r in range(img.height)]
        img.step += 8  # padded rows, as some drivers send them: valid
        img.data = b''.join(rows)
        self.send(img, info, tr, self.new_stamp())
        time.sleep(1.0)
        now = self.counters()
        self.assertEqual(now.frames_rejected, before.frames_rejected + 2, str(now))
        self.assertGreaterEqual(now.frames_received, before.frames_received + 3, str(now))
        self.assert_still_publishing()

    def test_04_invalid_poses_leave_frames_without_a_pose(self):
        before = self.counters()
        img, info, tr = self.frame()
        tr.transform.translation.x = float('nan')
        self.send(img, info, tr, self.new_stamp())
        img, info, tr = self.frame()
        q = tr.transform.rotation
        q.x, q.y, q.z, q.w = 2 * q.x, 2 * q.y, 2 * q.z, 2 * q.w  # not a rotation
        self.send(img, info, tr, self.new_stamp())
        self.assertTrue(wait_until(
            lambda: self.status.last().frames_without_pose >= before.frames_without_pose + 2,
            15), 'frames with invalid poses not counted: %s' % self.status.last())
        self.assert_still_publishing()

    def test_05_time_going_backwards_is_survived(self):
        before = self.counters()
        img, info, tr = self.frame()
        self.send(img, info, tr, self.stamp - rospy.Duration(5))  # older than what was used
        time.sleep(1.0)
        now = self.counters()
        self.assertGreater(now.frames_received, before.frames_received, str(now))
        self.assertEqual(now.keyframes, before.keyframes, 'an old frame became a keyframe')
        self.assert_still_publishing()

    def test_06_late_and_out_of_order_tf_still_gives_poses(self):
        before = self.counters()
        # The pose arrives 0.2 s after its image (within ~tf_wait_timeout).
        img, info, tr = self.frame()
        self.send(img, info, tr, self.new_stamp(), tf_first=False, tf_delay=0.2)
        # Two frames whose poses arrive newest first.
        a, b = self.frame(), self.frame()
        ta, tb = self.new_stamp(), self.new_stamp()
        a[2].header.stamp, b[2].header.stamp = ta, tb
        self.send(a[0], a[1], None, ta, pause=0.05)
        self.send(b[0], b[1], None, tb, pause=0.05)
        self.tf_pub.publish(TFMessage(transforms=[b[2]]))
        self.tf_pub.publish(TFMessage(transforms=[a[2]]))
        time.sleep(1.5)
        now = self.counters()
        self.assertEqual(now.frames_without_pose, before.frames_without_pose, str(now))
        self.assert_still_publishing()

    def test_07_a_burst_at_ten_times_the_rate_is_survived(self):
        before = self.counters()
        for _ in range(30):
            img, info, tr = self.frame()
            self.send(img, info, tr, self.new_stamp(0.05), pause=0.05)
        self.assertTrue(wait_until(
            lambda: self.status.last().frames_received >= before.frames_received + 25, 20),
            str(self.status.last()))
        self.assert_still_publishing()

    def test_08_full_disk_when_saving_the_weights(self):
        with open(self.weights_path, 'rb') as f:
            previous = f.read()
        res = self.save_weights()
        self.assertFalse(res.success, res.message)
        self.assertIn('could not save the weights', res.message)
        self.assertIn('unchanged', res.message)  # what was there before is kept
        with open(self.weights_path, 'rb') as f:
            self.assertEqual(f.read(), previous, 'the previous weights file was changed')
        leftovers = [n for n in os.listdir(os.path.dirname(self.weights_path)) if '.tmp' in n]
        self.assertEqual(leftovers, [], 'temporary files left')

        def reported():
            st = self.diagnostic(': storage')
            return st is not None and st.level == 2 and 'could not save the weights' in st.message
        self.assertTrue(wait_until(reported, 5), 'the failed save is not on /diagnostics')
        self.assertGreaterEqual(int(self.diagnostic(': storage', 'saves_failed')), 1)
        self.assert_still_publishing()

    def test_09_a_pose_jump_is_reported_and_mapping_goes_on_from_the_new_pose(self):
        # A relocalisation: from one frame to the next the localisation moves the camera by
        # 100 m (200 m/s at the camera's 0.5 s, far over pose_jump_max_speed 10 m/s), and stays.
        before = self.counters()
        depth_before = self.depth.count()
        log_before = len(self.rosout.all())

        def jumped():
            img, info, tr = self.frame()
            tr.transform.translation.x += 100.0
            return img, info, tr
        first_jumped = self.new_stamp()
        self.send(*jumped(), first_jumped, pause=0.5)
        for _ in range(7):
            self.send(*jumped(), self.new_stamp(), pause=0.5)
        self.assertTrue(wait_until(
            lambda: self.status.last().pose_jumps >= before.pose_jumps + 1, 20),
            'the jump is not counted on ~adaptation: %s' % self.status.last())
        self.assertIn('pose jump', self.status.last().last_pose_jump)
        self.assertTrue(wait_until(
            lambda: int(self.diagnostic(': input', 'pose_jumps') or 0) >= before.pose_jumps + 1,
            10), 'the jump is not on /diagnostics')
        self.assertTrue(wait_until(lambda: any(
            m.level == Log.WARN and m.name == NODE and 'pose jump' in m.msg
            for m in self.rosout.all()[log_before:]), 10), 'no warning on /rosout')
        # Mapping resumes from the new pose: windows of the new segment give depth (a depth
        # map stamped at or after the first frame of the new pose).
        self.assertTrue(wait_until(lambda: any(
            d.header.stamp >= first_jumped for d in self.depth.all()[depth_before:]), 60),
            'no depth from the new pose')


if __name__ == '__main__':
    rostest.rosrun(PKG, 'mapping_node_faults_check', MappingNodeFaultsTest, sys.argv)
