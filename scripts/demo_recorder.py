#!/usr/bin/env python3
"""Records one run of the mapping node for the demo (launch/demo.launch).

Reads the replayed bag itself (ground-truth depth and the reference images, by stamp), listens
to what the node publishes (~depth/image with its camera_info, ~confidence, ~adaptation), waits
until the bag has been played and the node has nothing left to infer, asks the node to save its
map and weights, and writes into ~out:

  keyframes.csv    one row per published depth map: stamp, wall time, weights version, depth
                   error against the bag's ground truth (AbsRel, MAE, RMSE, delta < 1.25,
                   within 5 / 10 cm)
  adaptation.csv   every ~adaptation message (state, steps, L_self, held-out errors, counters)
  adaptation.png   L_self per step, held-out error of serving vs candidate weights, and the
                   depth error per keyframe with the weights version
  strip.png        reference / depth / confidence / ground truth / error of a few keyframes
  metrics.json     the run in numbers (read by scripts/demo_summary.py)
  map.ply, weights.pt  through the node's ~save_map and ~save_weights services

Then it shuts down; demo.launch marks it required, so roslaunch ends with it.
Runs with Debian's /usr/bin/python3 (rospy, rosbag, numpy, matplotlib).
"""
import csv
import json
import math
import os
import sys
import threading
import time

import numpy as np
import rosbag
import rospy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image
from std_srvs.srv import Trigger

from adaptive_mvs.msg import AdaptationStatus

STATUS_FIELDS = [
    'state', 'enabled', 'steps', 'accepted_updates', 'rejected_updates',
    'rejected_inconsistent', 'rollbacks', 'reverts', 'dropped_steps', 'pending_steps', 'loss',
    'loss_running', 'holdout_error_serving', 'holdout_error_candidate', 'holdout_gain_t',
    'learning_rate', 'replay_size', 'holdout_windows',
    'weights_version', 'adaptation_ms', 'mean_adaptation_ms', 'frames_received',
    'frames_unsupported', 'frames_without_pose', 'frames_rejected', 'keyframes',
    'keyframes_dropped', 'inferences', 'inference_ms', 'mean_inference_ms', 'map_voxels',
    'last_event']
METRIC_KEYS = ['abs_rel', 'mae', 'rmse', 'delta_1_25', 'within_5cm', 'within_10cm']


def fail(message):
    rospy.logfatal('demo_recorder: ' + message)
    sys.stderr.write('demo_recorder: ' + message + '\n')
    rospy.signal_shutdown(message)
    sys.exit(1)


def image_to_array(msg):
    """sensor_msgs/Image (32FC1, rgb8, bgr8, mono8) -> numpy array (honours step)."""
    rows = np.frombuffer(msg.data, dtype=np.uint8).reshape(msg.height, msg.step)
    if msg.encoding == '32FC1':
        dtype = '>f4' if msg.is_bigendian else '<f4'
        return rows[:, :msg.width * 4].copy().view(dtype).reshape(
            msg.height, msg.width).astype(np.float32)
    if msg.encoding in ('rgb8', 'bgr8'):
        a = rows[:, :msg.width * 3].reshape(msg.height, msg.width, 3)
        return a[:, :, ::-1].copy() if msg.encoding == 'bgr8' else a.copy()
    if msg.encoding == 'mono8':
        return rows[:, :msg.width].copy()
    raise ValueError('unsupported encoding %s' % msg.encoding)


def resample_to(gt, gt_k, shape, k):
    """Nearest sample of a ground-truth depth image (intrinsics gt_k) on the pixel grid of a
    depth image of `shape` with intrinsics k (same optical centre, no rotation)."""
    h, w = shape
    xs = (np.arange(w) + 0.5 - k[2]) / k[0] * gt_k[0] + gt_k[2]
    ys = (np.arange(h) + 0.5 - k[5]) / k[4] * gt_k[4] + gt_k[5]
    xi = np.floor(xs).astype(int)
    yi = np.floor(ys).astype(int)
    inside_x = (xi >= 0) & (xi < gt.shape[1])
    inside_y = (yi >= 0) & (yi < gt.shape[0])
    out = np.full((h, w), np.nan, np.float32)
    sub = gt[np.ix_(yi[inside_y], xi[inside_x])]
    out[np.ix_(np.nonzero(inside_y)[0], np.nonzero(inside_x)[0])] = sub
    return out


def depth_metrics(est, gt):
    valid = np.isfinite(gt) & (gt > 0) & np.isfinite(est) & (est > 0)
    if valid.sum() < 10:
        return None
    e, g = est[valid].astype(np.float64), gt[valid].astype(np.float64)
    err = np.abs(e - g)
    ratio = np.maximum(e / g, g / e)
    return {'abs_rel': float(np.mean(err / g)), 'mae': float(np.mean(err)),
            'rmse': float(np.sqrt(np.mean(err ** 2))),
            'delta_1_25': float(np.mean(ratio < 1.25)),
            'within_5cm': float(np.mean(err < 0.05)), 'within_10cm': float(np.mean(err < 0.10)),
            'valid_pixels': int(valid.sum())}


class Bag(object):
    """Ground-truth depth, reference images and timing of the replayed bag."""

    def __init__(self, path, image_topic, depth_topic):
        if not os.path.isfile(path):
            fail('bag %s does not exist' % path)
        self.gt, self.images = {}, {}
        self.gt_k = None
        self.first_stamp = self.last_stamp = None
        self.num_images = 0
        info_topic = depth_topic.rsplit('/', 1)[0] + '/camera_info'
        with rosbag.Bag(path) as bag:
            for topic, msg, _ in bag.read_messages(topics=[image_topic, depth_topic, info_topic]):
                stamp = msg.header.stamp.to_nsec()
                if topic == image_topic:
                    self.images[stamp] = msg
                    self.num_images += 1
                    self.first_stamp = stamp if self.first_stamp is None else self.first_stamp
                    self.last_stamp = stamp
                elif topic == depth_topic:
                    self.gt[stamp] = msg
                elif self.gt_k is None:
                    self.gt_k = list(msg.K)
        if self.num_images == 0:
            fail('bag %s has no images on %s (set ~image_topic)' % (path, image_topic))
        if not self.gt or self.gt_k is None:
            fail('bag %s has no ground-truth depth on %s with %s (make it with amvs make-bag '
                 '--with-depth)' % (path, depth_topic, info_topic))


class DemoRecorder(object):
    def __init__(self):
        self.out = os.path.abspath(os.path.expanduser(rospy.get_param('~out')))
        self.node = rospy.get_param('~node', '/adaptive_mvs').rstrip('/')
        # With the continuous budget the node steps for as long as it runs: its steps are no
        # sign of work left (granted steps are, with the keyframes budget).
        self.continuous = rospy.get_param(self.node + '/adaptation_budget',
                                          'keyframes') == 'continuous'
        self.label = rospy.get_param('~label', 'run')
        self.quiet_s = float(rospy.get_param('~quiet_seconds', 8.0))
        self.max_wait_s = float(rospy.get_param('~max_wait_seconds', 1800.0))
        self.strip_rows = int(rospy.get_param('~strip_keyframes', 4))
        os.makedirs(self.out, exist_ok=True)
        # metrics.json means "this run is recorded": never leave an earlier run's behind
        stale = os.path.join(self.out, 'metrics.json')
        if os.path.exists(stale):
            os.remove(stale)
        self.lock = threading.Lock()
        self.depth, self.depth_info, self.conf = {}, {}, {}
        self.depth_wall = {}
        self.status = []
        self.clock_ns = 0
        self.clock_change_wall = time.time()
        self.first_clock_wall = None
        self.bag = None
        self.last_change_wall = time.time()
        self.start_wall = None
        rospy.Subscriber('/clock', Clock, self.on_clock, queue_size=10)
        rospy.Subscriber(self.node + '/depth/image', Image, self.on_depth, queue_size=50)
        rospy.Subscriber(self.node + '/depth/camera_info', CameraInfo, self.on_depth_info,
                         queue_size=50)
        rospy.Subscriber(self.node + '/confidence', Image, self.on_conf, queue_size=50)
        rospy.Subscriber(self.node + '/adaptation', AdaptationStatus, self.on_status,
                         queue_size=100)
        # Subscribed first: reading a large bag takes a while, and the replay does not wait.
        self.bag = Bag(rospy.get_param('~bag'), rospy.get_param('~image_topic', '/camera/image_raw'),
                       rospy.get_param('~depth_topic', '/camera/depth/image'))
        with self.lock:
            if self.start_wall is None and self.clock_ns >= self.bag.first_stamp:
                self.start_wall = self.first_clock_wall or time.time()

    # --- callbacks -----------------------------------------------------------------------
    def on_clock(self, msg):
        with self.lock:
            if msg.clock.to_nsec() != self.clock_ns:
                self.clock_change_wall = time.time()
            self.clock_ns = msg.clock.to_nsec()
            if self.first_clock_wall is None and self.clock_ns > 0:
                self.first_clock_wall = time.time()
            if self.start_wall is None and self.bag is not None and \
                    self.clock_ns >= self.bag.first_stamp:
                self.start_wall = time.time()

    def on_depth(self, msg):
        with self.lock:
            stamp = msg.header.stamp.to_nsec()
            self.depth[stamp] = msg
            self.depth_wall[stamp] = time.time()
            self.last_change_wall = time.time()

    def on_depth_info(self, msg):
        with self.lock:
            self.depth_info[msg.header.stamp.to_nsec()] = list(msg.K)

    def on_conf(self, msg):
        with self.lock:
            self.conf[msg.header.stamp.to_nsec()] = msg

    def on_status(self, msg):
        with self.lock:
            if self.status and ((msg.steps != self.status[-1][1].steps and not self.continuous)
                                or msg.pending_steps != self.status[-1][1].pending_steps):
                self.last_change_wall = time.time()
            self.status.append((time.time(), msg))

    # --- waiting -------------------------------------------------------------------------
    def wait_until_done(self):
        begin = time.time()
        rospy.loginfo('demo_recorder [%s]: waiting for the bag (%d images) to be replayed',
                      self.label, self.bag.num_images)
        last_report = 0.0
        while not rospy.is_shutdown():
            now = time.time()
            with self.lock:
                # rosbag play's last /clock can stop a little before the last message: the
                # bag counts as played near its end or once the clock stops (wall clock)
                played = self.clock_ns >= self.bag.last_stamp - 500000000 or (
                    self.clock_ns >= self.bag.first_stamp + 1000000000 and
                    now - self.clock_change_wall > 3.0)
                status = self.status[-1][1] if self.status else None
                quiet = now - self.last_change_wall
                n = len(self.depth)
            if now - last_report > 10.0:
                last_report = now
                rospy.loginfo('demo_recorder [%s]: %d depth maps, %s, bag %s', self.label, n,
                              'no status yet' if status is None else
                              'keyframes %d, inferred %d, dropped %d, adaptation steps %d' % (
                                  status.keyframes, status.inferences, status.keyframes_dropped,
                                  status.steps),
                              'played' if played else 'playing')
            if played and status is not None and status.pending_steps == 0 and \
                    quiet > self.quiet_s:
                return
            if now - begin > self.max_wait_s:
                rospy.logwarn('demo_recorder [%s]: stopped waiting after %.0f s', self.label,
                              self.max_wait_s)
                return
            time.sleep(0.2)

    def save(self, service, path_name):
        name = self.node + '/' + service
        try:
            rospy.wait_for_service(name, timeout=30.0)
            reply = rospy.ServiceProxy(name, Trigger)()
        except (rospy.ROSException, rospy.ServiceException) as e:
            rospy.logerr('demo_recorder: %s failed: %s', name, e)
            return None
        rospy.loginfo('demo_recorder: %s: %s', name, reply.message)
        return os.path.join(self.out, path_name) if reply.success else None

    # --- results -------------------------------------------------------------------------
    def evaluate(self):
        rows = []
        versions = [(wall, s.weights_version) for wall, s in self.status]
        for stamp in sorted(self.depth):
            msg = self.depth[stamp]
            k = self.depth_info.get(stamp)
            gt_msg = self.bag.gt.get(stamp)
            if k is None or gt_msg is None:
                continue
            est = image_to_array(msg)
            gt = resample_to(image_to_array(gt_msg), self.bag.gt_k, est.shape, k)
            m = depth_metrics(est, gt)
            if m is None:
                continue
            wall = self.depth_wall[stamp]
            version = 0
            for t, v in versions:
                if t <= wall:
                    version = v
            m.update({'stamp': stamp * 1e-9, 'wall': wall, 'weights_version': version})
            rows.append(m)
        return rows

    def write_csv(self, rows):
        with open(os.path.join(self.out, 'keyframes.csv'), 'w', newline='') as f:
            w = csv.writer(f)
            w.writerow(['index', 'stamp', 'wall_s', 'weights_version'] + METRIC_KEYS +
                       ['valid_pixels'])
            t0 = self.start_wall or (rows[0]['wall'] if rows else 0.0)
            for i, r in enumerate(rows):
                w.writerow([i, '%.6f' % r['stamp'], '%.3f' % (r['wall'] - t0),
                            r['weights_version']] + ['%.6f' % r[k] for k in METRIC_KEYS] +
                           [r['valid_pixels']])
        with open(os.path.join(self.out, 'adaptation.csv'), 'w', newline='') as f:
            w = csv.writer(f)
            w.writerow(['wall_s', 'stamp'] + STATUS_FIELDS)
            t0 = self.start_wall or (self.status[0][0] if self.status else 0.0)
            for wall, s in self.status:
                w.writerow(['%.3f' % (wall - t0), '%.6f' % s.header.stamp.to_sec()] +
                           [getattr(s, name) for name in STATUS_FIELDS])

    def plot(self, rows):
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(3, 1, figsize=(8, 9))
        steps, loss, running, t_hold, serving, candidate = [], [], [], [], [], []
        t0 = self.start_wall or 0.0
        seen = set()
        for wall, s in self.status:
            if s.steps > 0 and s.steps not in seen:
                seen.add(s.steps)
                steps.append(s.steps)
                loss.append(s.loss)
                running.append(s.loss_running)
            if s.holdout_error_serving > 0:
                t_hold.append(wall - t0)
                serving.append(s.holdout_error_serving)
                candidate.append(s.holdout_error_candidate)
        ax = axes[0]
        if steps:
            ax.plot(steps, loss, '.', label='L_self of the step')
            ax.plot(steps, running, '-', label='running mean')
            ax.legend()
        else:
            ax.text(0.5, 0.5, 'no adaptation steps (adaptation off)', ha='center',
                    transform=ax.transAxes)
        ax.set_xlabel('adaptation step')
        ax.set_ylabel('L_self')
        ax.set_title('%s: online self-supervised adaptation' % self.label)
        ax = axes[1]
        if t_hold:
            ax.plot(t_hold, serving, '-', label='serving weights')
            ax.plot(t_hold, candidate, '--', label='candidate weights')
            ax.legend()
        ax.set_xlabel('wall-clock s since the replay started')
        ax.set_ylabel('held-out photometric error')
        ax = axes[2]
        if rows:
            idx = np.arange(len(rows))
            ax.plot(idx, [r['abs_rel'] for r in rows], 'o-', ms=3, label='AbsRel')
            ax2 = ax.twinx()
            ax2.step(idx, [r['weights_version'] for r in rows], 'r-', where='post', alpha=0.5)
            ax2.set_ylabel('weights version', color='r')
            ax.legend(loc='upper left')
        ax.set_xlabel('published depth map')
        ax.set_ylabel('AbsRel vs ground truth')
        fig.tight_layout()
        fig.savefig(os.path.join(self.out, 'adaptation.png'), dpi=90)
        plt.close(fig)

    def strip(self, rows):
        import matplotlib
        matplotlib.use('Agg')
        import matplotlib.pyplot as plt
        if not rows:
            return None
        n = min(self.strip_rows, len(rows))
        picks = [rows[int(round(i * (len(rows) - 1) / max(n - 1, 1)))] for i in range(n)]
        fig, axes = plt.subplots(n, 5, figsize=(15, 2.6 * n), squeeze=False)
        titles = ['reference', 'depth (m)', 'confidence', 'ground truth (m)', '|error| (m)']
        for row, r in zip(axes, picks):
            stamp = int(round(r['stamp'] * 1e9))
            stamp = min(self.depth, key=lambda s: abs(s - stamp))
            est = image_to_array(self.depth[stamp])
            k = self.depth_info[stamp]
            gt = resample_to(image_to_array(self.bag.gt[stamp]), self.bag.gt_k, est.shape, k)
            conf = image_to_array(self.conf[stamp]) if stamp in self.conf else None
            ref = image_to_array(self.bag.images[stamp]) if stamp in self.bag.images else None
            finite = gt[np.isfinite(gt)]
            lo, hi = (np.percentile(finite, 2), np.percentile(finite, 98)) if finite.size else (0, 1)
            panels = [(ref, None, None, None), (est, 'viridis', lo, hi),
                      (conf, 'magma', 0.0, 1.0), (gt, 'viridis', lo, hi),
                      (np.abs(est - gt), 'inferno', 0.0, max(0.2 * hi, 1e-3))]
            for ax, title, (img, cmap, vmin, vmax) in zip(row, titles, panels):
                ax.axis('off')
                if img is None:
                    continue
                im = ax.imshow(img, cmap=cmap, vmin=vmin, vmax=vmax, interpolation='nearest')
                if cmap is not None:
                    fig.colorbar(im, ax=ax, fraction=0.035)
                ax.set_title('%s, t=%.1f s' % (title, r['stamp'] - self.bag.first_stamp * 1e-9)
                             if title == 'reference' else title, fontsize=9)
        fig.suptitle('%s: AbsRel of these maps %s' % (
            self.label, ', '.join('%.3f' % r['abs_rel'] for r in picks)))
        fig.tight_layout()
        path = os.path.join(self.out, 'strip.png')
        fig.savefig(path, dpi=80)
        plt.close(fig)
        return path

    def run(self):
        self.wait_until_done()
        end_wall = time.time()
        map_path = self.save('save_map', 'map.ply')
        weights_path = self.save('save_weights', 'weights.pt')
        with self.lock:
            rows = self.evaluate()
            status = self.status[-1][1] if self.status else None
        if not rows:
            fail('no depth map of the node could be compared with the ground truth (did the '
                 'node publish ~depth/image? see its log)')
        self.write_csv(rows)
        self.plot(rows)
        strip = self.strip(rows)
        walls = [r['wall'] for r in rows]
        start = self.start_wall or walls[0]
        replay_s = max(walls[-1] - start, 1e-6)
        half = len(rows) // 2
        summary = {
            'label': self.label,
            'adaptation_enabled': bool(status.enabled) if status else None,
            'depth_maps': len(rows),
            'mean': {k: float(np.mean([r[k] for r in rows])) for k in METRIC_KEYS},
            'first_half_abs_rel': float(np.mean([r['abs_rel'] for r in rows[:half]]))
            if half else None,
            'second_half_abs_rel': float(np.mean([r['abs_rel'] for r in rows[half:]])),
            'replay_wall_s': replay_s,
            'keyframes_per_s': len(rows) / replay_s,
            'bag_images': self.bag.num_images,
            'bag_seconds': (self.bag.last_stamp - self.bag.first_stamp) * 1e-9,
            'files': {'map': map_path, 'weights': weights_path, 'strip': strip,
                      'keyframes_csv': os.path.join(self.out, 'keyframes.csv'),
                      'adaptation_csv': os.path.join(self.out, 'adaptation.csv'),
                      'adaptation_plot': os.path.join(self.out, 'adaptation.png')},
        }
        if status is not None:
            summary['node'] = {name: getattr(status, name) for name in STATUS_FIELDS}
        tmp = os.path.join(self.out, '.metrics.json.tmp')
        with open(tmp, 'w') as f:
            json.dump(summary, f, indent=2)
        os.replace(tmp, os.path.join(self.out, 'metrics.json'))
        rospy.loginfo('demo_recorder [%s]: %d depth maps, AbsRel %.3f, %.2f keyframes/s; '
                      'results in %s', self.label, len(rows), summary['mean']['abs_rel'],
                      summary['keyframes_per_s'], self.out)
        rospy.signal_shutdown('demo run recorded')


if __name__ == '__main__':
    rospy.init_node('demo_recorder')
    DemoRecorder().run()
