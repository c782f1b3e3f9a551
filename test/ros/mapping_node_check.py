#!/usr/bin/env python3
"""rostest checker of the mapping node (test/ros/mapping_node.test).

Waits for the node, replays the bag with `rosbag play --clock` (use_sim_time), and checks what
the node publishes against the bag: depth / confidence / cloud / map arrive with the right
encodings, frames and stamps, depth is close to the bag's ground truth, the services work, bad
input (an unsupported encoding, an image without a transform) is counted and reported while the
node keeps running, and adaptation changed the weights.

Runs with Debian's /usr/bin/python3 (rospy, rosbag, numpy); scripts/test.sh puts /usr/bin first
on PATH. Waits use wall-clock time: with use_sim_time the ROS clock stops with the bag.
"""
import hashlib
import os
import subprocess
import sys
import threading
import time
import unittest

import numpy as np
import rosbag
import rospy
import rostest
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from std_srvs.srv import SetBool, Trigger
from tf2_msgs.msg import TFMessage

from adaptive_mvs.msg import AdaptationStatus

PKG = 'adaptive_mvs'


def image_to_array(msg):
    """32FC1 Image -> float32 array [h, w] (honours step)."""
    if msg.encoding != '32FC1':
        raise ValueError('expected 32FC1, got ' + msg.encoding)
    rows = np.frombuffer(msg.data, dtype=np.uint8).reshape(msg.height, msg.step)
    dtype = '>f4' if msg.is_bigendian else '<f4'
    return rows[:, :msg.width * 4].copy().view(dtype).reshape(msg.height, msg.width).astype(
        np.float32)


def cloud_size(msg):
    return msg.width * msg.height


def field_names(msg):
    return [f.name for f in msg.fields]


def file_digest(path):
    with open(path, 'rb') as f:
        return hashlib.sha256(f.read()).hexdigest()


def wait_until(predicate, timeout, period=0.1):
    """Wall-clock wait (sim time is frozen once the bag has ended)."""
    end = time.time() + timeout
    while time.time() < end and not rospy.is_shutdown():
        if predicate():
            return True
        time.sleep(period)
    return predicate()


def load_frames(bag):
    """The bag's posed frames as [image, camera_info, transform world -> camera] and its static
    transforms."""
    frames, transforms, infos, static = [], {}, [], []
    with rosbag.Bag(bag) as b:
        for topic, msg, _ in b.read_messages(topics=['/tf', '/tf_static', '/camera/camera_info',
                                                      '/camera/image_raw']):
            if topic == '/tf':
                for t in msg.transforms:
                    transforms[t.header.stamp.to_nsec()] = t
            elif topic == '/tf_static':
                static.extend(msg.transforms)
            elif topic == '/camera/camera_info':
                infos.append(msg)
            else:
                frames.append([msg, None, transforms.get(msg.header.stamp.to_nsec())])
    for f in frames:
        f[1] = min(infos, key=lambda i: abs((i.header.stamp - f[0].header.stamp).to_sec()))
    return [f for f in frames if f[2] is not None], static


def camera_publishers(static):
    """Publishers of a camera driver and a localisation (image, camera_info, tf) on the topics
    of `amvs make-bag`'s bags, with the static transforms latched on /tf_static."""
    image_pub = rospy.Publisher('/camera/image_raw', Image, queue_size=50)
    info_pub = rospy.Publisher('/camera/camera_info', CameraInfo, queue_size=50)
    tf_pub = rospy.Publisher('/tf', TFMessage, queue_size=200)
    tf_static_pub = rospy.Publisher('/tf_static', TFMessage, queue_size=1, latch=True)
    tf_static_pub.publish(TFMessage(transforms=static))
    return image_pub, info_pub, tf_pub, tf_static_pub


class Recorder(object):
    """Keeps every message of a topic (thread-safe)."""

    def __init__(self, topic, msg_type):
        self.lock = threading.Lock()
        self.messages = []
        self.sub = rospy.Subscriber(topic, msg_type, self._cb, queue_size=100)

    def _cb(self, msg):
        with self.lock:
            self.messages.append(msg)

    def all(self):
        with self.lock:
            return list(self.messages)

    def count(self):
        with self.lock:
            return len(self.messages)

    def last(self):
        with self.lock:
            return self.messages[-1] if self.messages else None


class MappingNodeTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node('mapping_node_check')
        cls.node = rospy.get_param('~node', '/adaptive_mvs')
        cls.bag_path = rospy.get_param('~bag')
        cls.rate = float(rospy.get_param('~rate', 1.0))
        cls.max_abs_rel = float(rospy.get_param('~max_abs_rel', 0.3))
        cls.default_model = rospy.get_param('~default_model')
        cls.image_topic = rospy.get_param('~image_topic', '/camera/image_raw')
        cls.info_topic = rospy.get_param('~camera_info_topic', '/camera/camera_info')
        cls.depth_gt_topic = rospy.get_param('~depth_gt_topic', '/camera/depth/image')
        cls.camera_frame = rospy.get_param('~camera_frame', 'camera_optical')
        cls.world_frame = rospy.get_param('~world_frame', 'world')
        cls.map_path = rospy.get_param(cls.node + '/map_path')
        cls.weights_path = rospy.get_param(cls.node + '/weights_path')
        for path in (cls.map_path, cls.weights_path):
            if os.path.exists(path):
                os.remove(path)

        # What the bag holds: the image stamps and the ground-truth depth by stamp.
        cls.image_stamps = set()
        cls.depth_gt = {}
        with rosbag.Bag(cls.bag_path) as bag:
            for topic, msg, _ in bag.read_messages(topics=[cls.image_topic,
                                                           cls.depth_gt_topic]):
                stamp = msg.header.stamp.to_nsec()
                if topic == cls.image_topic:
                    cls.image_stamps.add(stamp)
                else:
                    cls.depth_gt[stamp] = image_to_array(msg)
        cls.last_bag_stamp = max(cls.image_stamps)

        n = cls.node
        cls.depth = Recorder(n + '/depth', Image)
        cls.depth_image = Recorder(n + '/depth/image', Image)
        cls.depth_info = Recorder(n + '/depth/camera_info', CameraInfo)
        cls.confidence = Recorder(n + '/confidence', Image)
        cls.cloud = Recorder(n + '/cloud', PointCloud2)
        cls.map = Recorder(n + '/map', PointCloud2)
        cls.status = Recorder(n + '/adaptation', AdaptationStatus)
        cls.diagnostics = Recorder('/diagnostics', DiagnosticArray)
        cls.image_pub = rospy.Publisher(cls.image_topic, Image, queue_size=10)
        cls.info_pub = rospy.Publisher(cls.info_topic, CameraInfo, queue_size=10)

        # The node loads its model before it offers services: then the bag can start.
        t0 = time.time()
        rospy.wait_for_service(n + '/save_map', timeout=60)
        rospy.loginfo('mapping_node_check: node ready after %.1f s', time.time() - t0)
        cls.srv = {name: rospy.ServiceProxy(n + '/' + name, Trigger)
                   for name in ('save_map', 'save_weights', 'reset_adaptation', 'clear_map')}
        cls.set_adaptation = rospy.ServiceProxy(n + '/set_adaptation', SetBool)
        # The node's subscribers must be connected before the first image is played.
        wait_until(lambda: all(r.sub.get_num_connections() > 0 for r in (
            cls.depth, cls.depth_image, cls.depth_info, cls.confidence, cls.cloud, cls.map,
            cls.status)), 10)
        time.sleep(1.0)

        t0 = time.time()
        # --delay: subscribers connect to each advertised topic before its first message.
        player = subprocess.run(['rosbag', 'play', '--clock', '-q', '--delay=1',
                                 '--rate=' + str(cls.rate), cls.bag_path], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, universal_newlines=True)
        cls.play_seconds = time.time() - t0
        if player.returncode != 0:
            raise RuntimeError('rosbag play failed:\n' + player.stdout)
        # Keyframes queued at the end of the bag are still being inferred.
        last_count = [-1, time.time()]

        def settled():
            c = cls.depth.count()
            if c != last_count[0]:
                last_count[:] = [c, time.time()]
            return c > 0 and time.time() - last_count[1] > 3.0
        wait_until(settled, 60)
        # And the map timer has published what was integrated.
        wait_until(lambda: cls.map.last() is not None and cloud_size(cls.map.last()) > 0, 10)
        rospy.loginfo('mapping_node_check: bag played in %.1f s; %d depth, %d cloud, %d map',
                      cls.play_seconds, cls.depth.count(), cls.cloud.count(), cls.map.count())

    def latest_status(self, after=None, timeout=5.0):
        """The first status message received after wall time `after` (default now)."""
        after = time.time() if after is None else after
        start = self.status.count()
        ok = wait_until(lambda: self.status.count() > start, timeout)
        self.assertTrue(ok, 'no ' + self.node + '/adaptation message within %.0f s' % timeout)
        return self.status.last()

    def test_01_depth_and_confidence(self):
        depth = self.depth.all()
        self.assertGreater(len(depth), 0, 'no message on ' + self.node + '/depth')
        infos = {m.header.stamp.to_nsec(): m for m in self.depth_info.all()}
        # ~depth/image + ~depth/camera_info: the same depth as an image_transport camera pair.
        paired = {m.header.stamp.to_nsec(): m for m in self.depth_image.all()}
        errors = []
        for msg in depth:
            self.assertEqual(msg.encoding, '32FC1')
            self.assertEqual(msg.header.frame_id, self.camera_frame)
            stamp = msg.header.stamp.to_nsec()
            self.assertIn(stamp, self.image_stamps,
                          'depth stamp %d is not the stamp of an image in the bag' % stamp)
            info = infos.get(stamp)
            self.assertIsNotNone(info, 'no depth/camera_info with the stamp of depth %d' % stamp)
            self.assertEqual((info.width, info.height), (msg.width, msg.height))
            self.assertEqual(info.header.frame_id, self.camera_frame)
            self.assertIn(stamp, paired, 'no depth/image with the stamp of depth %d' % stamp)
            self.assertEqual(paired[stamp].data, msg.data)
            d = image_to_array(msg)
            valid = np.isfinite(d)
            self.assertTrue(valid.any(), 'depth without a single valid pixel')
            self.assertTrue((d[valid] > 0).all(), 'REP 118: invalid depth must be NaN, not <= 0')
            gt = self.depth_gt.get(stamp)
            if gt is None:
                continue
            # Nearest ground-truth pixel of each depth pixel (depth is at the network's grid).
            ys = ((np.arange(msg.height) + 0.5) * gt.shape[0] / msg.height).astype(int)
            xs = ((np.arange(msg.width) + 0.5) * gt.shape[1] / msg.width).astype(int)
            g = gt[np.ix_(ys, xs)]
            both = valid & np.isfinite(g) & (g > 0)
            if both.sum() > 0:
                errors.append(float(np.mean(np.abs(d[both] - g[both]) / g[both])))
        self.assertGreater(len(errors), 0, 'no depth message had ground truth in the bag')
        abs_rel = float(np.mean(errors))
        rospy.loginfo('mapping_node_check: AbsRel %.3f over %d depth maps (bound %.2f)',
                      abs_rel, len(errors), self.max_abs_rel)
        print('AbsRel %.3f over %d depth maps (bound %.2f)' % (abs_rel, len(errors),
                                                               self.max_abs_rel))
        self.assertLess(abs_rel, self.max_abs_rel)

        confidence = self.confidence.all()
        self.assertGreater(len(confidence), 0, 'no message on ' + self.node + '/confidence')
        for msg in confidence:
            self.assertEqual(msg.encoding, '32FC1')
            self.assertEqual(msg.header.frame_id, self.camera_frame)
            self.assertIn(msg.header.stamp.to_nsec(), self.image_stamps)
            c = image_to_array(msg)
            c = c[np.isfinite(c)]
            self.assertTrue(((c >= 0) & (c <= 1)).all(), 'confidence outside [0, 1]')

    def test_02_cloud_and_map(self):
        clouds = self.cloud.all()
        self.assertGreater(len(clouds), 0, 'no message on ' + self.node + '/cloud')
        for msg in clouds:
            self.assertEqual(msg.header.frame_id, self.camera_frame)
            self.assertEqual(field_names(msg), ['x', 'y', 'z', 'rgb', 'confidence'])
            self.assertIn(msg.header.stamp.to_nsec(), self.image_stamps)
        self.assertTrue(any(cloud_size(m) > 0 for m in clouds), 'every keyframe cloud empty')
        maps = self.map.all()
        self.assertGreater(len(maps), 0, 'no message on ' + self.node + '/map')
        for msg in maps:
            self.assertEqual(msg.header.frame_id, self.world_frame)
            self.assertEqual(field_names(msg), ['x', 'y', 'z', 'rgb', 'confidence'])
        self.assertGreater(cloud_size(maps[-1]), 0, 'the map is still empty after the bag')

    def test_03_adaptation_changed_the_weights(self):
        # Steps granted near the end of the bag may still be running.
        wait_until(lambda: self.status.last() is not None and
                   self.status.last().accepted_updates > 0, 60)
        status = self.latest_status()
        rospy.loginfo('mapping_node_check: adaptation %s, %d steps, %d accepted, version %d, '
                      'loss %.4f, %d keyframes, %d inferred, %d dropped, %.0f ms inference, '
                      '%.0f ms per step', status.state, status.steps, status.accepted_updates,
                      status.weights_version, status.loss, status.keyframes, status.inferences,
                      status.keyframes_dropped, status.mean_inference_ms,
                      status.mean_adaptation_ms)
        self.assertGreater(status.frames_received, 0)
        self.assertGreater(status.keyframes, 0)
        self.assertGreater(status.inferences, 0)
        self.assertGreater(status.steps, 0, 'no adaptation step was taken')
        self.assertGreater(status.accepted_updates, 0, 'adapted weights were never accepted')
        self.assertGreater(status.weights_version, 0, 'the serving weights never changed')
        res = self.srv['save_weights']()
        self.assertTrue(res.success, res.message)
        self.assertTrue(os.path.isfile(self.weights_path), res.message)
        self.assertNotEqual(file_digest(self.weights_path), file_digest(self.default_model),
                            'saved weights are the default weights')

    def test_04_save_map(self):
        res = self.srv['save_map']()
        self.assertTrue(res.success, res.message)
        with open(self.map_path, 'rb') as f:
            self.assertEqual(f.read(4), b'ply\n', self.map_path + ' is not a PLY file')

    def test_05_pause_reset_resume(self):
        res = self.set_adaptation(False)
        self.assertTrue(res.success, res.message)
        status = self.latest_status()
        self.assertEqual(status.state, 'paused')
        self.assertFalse(status.enabled)
        res = self.srv['reset_adaptation']()
        self.assertTrue(res.success, res.message)
        status = self.latest_status()
        self.assertEqual(status.steps, 0, 'steps not reset by ~reset_adaptation')
        res = self.set_adaptation(True)
        self.assertTrue(res.success, res.message)
        status = self.latest_status()
        self.assertTrue(status.enabled)
        self.assertNotEqual(status.state, 'paused')

    def test_06_bad_input_is_reported_and_survived(self):
        before = self.latest_status()
        wait_until(lambda: self.image_pub.get_num_connections() > 0 and
                   self.info_pub.get_num_connections() > 0, 10)
        self.assertGreater(self.image_pub.get_num_connections(), 0,
                           'the node does not subscribe to ' + self.image_topic)
        # Well after the bag, so that no frame of the bag is "newer".
        last = self.last_bag_stamp
        stamp = rospy.Time(last // 10**9, last % 10**9) + rospy.Duration(10)

        def publish(encoding, channels, frame_id, stamp):
            img = Image()
            img.header.stamp = stamp
            img.header.frame_id = frame_id
            img.width, img.height, img.encoding = 16, 8, encoding
            img.step = img.width * channels
            img.data = bytes(img.step * img.height)
            info = CameraInfo()
            info.header = img.header
            info.width, info.height = img.width, img.height
            info.K = [10, 0, 8, 0, 10, 4, 0, 0, 1]
            info.P = [10, 0, 8, 0, 0, 10, 4, 0, 0, 0, 1, 0]
            info.R = [1, 0, 0, 0, 1, 0, 0, 0, 1]
            self.image_pub.publish(img)
            self.info_pub.publish(info)

        # Image and camera_info travel on separate connections and the node pairs them by stamp
        # in a short queue (~image_queue_size): frames published back to back can overtake each
        # other's camera_info and be dropped unpaired, which a camera at frame rate never does.
        # Pace them like a camera.
        publish('16UC1', 2, self.camera_frame, stamp)
        time.sleep(0.3)  # wall time: /clock stopped with the bag
        publish('32FC1', 4, self.camera_frame, stamp + rospy.Duration(1))
        time.sleep(0.3)  # wall time: /clock stopped with the bag
        publish('rgb8', 3, 'frame_without_tf', stamp + rospy.Duration(2))

        def counted():
            s = self.status.last()
            return (s.frames_unsupported >= before.frames_unsupported + 2 and
                    s.frames_without_pose >= before.frames_without_pose + 1)
        self.assertTrue(wait_until(counted, 10),
                        'bad frames not counted: ' + str(self.status.last()))

        def reported():
            for array in self.diagnostics.all()[-3:]:
                for st in array.status:
                    if not st.name.endswith(': input'):
                        continue
                    values = {kv.key: kv.value for kv in st.values}
                    if ('16UC1' in values.get('unsupported_encodings', '') and
                            '32FC1' in values.get('unsupported_encodings', '') and
                            int(values.get('frames_without_pose', 0)) >= 1):
                        return True
            return False
        self.assertTrue(wait_until(reported, 5), '/diagnostics does not report the bad input')
        levels = [st.level for a in self.diagnostics.all() for st in a.status
                  if st.name.endswith(': input')]
        self.assertTrue(any(level >= 1 for level in levels), 'bad input never raised WARN')
        # Still running: services answer.
        res = self.srv['save_map']()
        self.assertTrue(res.success, res.message)

    def test_07_clear_map(self):
        before = self.map.count()
        size_before = cloud_size(self.map.last())
        res = self.srv['clear_map']()
        self.assertTrue(res.success, res.message)
        self.assertTrue(wait_until(lambda: self.map.count() > before, 10),
                        'no map published after ~clear_map')
        self.assertLess(cloud_size(self.map.last()), max(size_before, 1))


if __name__ == '__main__':
    rostest.rosrun(PKG, 'mapping_node_check', MappingNodeTest, sys.argv)
