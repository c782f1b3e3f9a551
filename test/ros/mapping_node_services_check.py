#!/usr/bin/env python3
"""Service calls while the mapping node starts and while it stops (rostest, real master).

The checker starts the node itself (rosrun), so that its five services are called from before
the node exists until after it has gone:
  - start-up: threads call ~save_map, ~save_weights, ~clear_map, ~reset_adaptation and
    ~set_adaptation in a loop from before the node is started, while it loads its model and
    maps the first frames; every call that reaches a service gets an answer (no exception, no
    crash) with the outcome it should have;
  - shutdown: with ~save_map, ~save_weights and ~set_adaptation still being called, the node is
    sent SIGINT: it exits with code 0 within a timeout, the map and weights it saved on the way
    out are complete and loadable (`amvs check`) and no temporary file is left;
  - the nodelet: loaded into a manager, called the same way, unloaded while the calls go on:
    the manager survives (it serves a second load) and the saved files are complete;
  - SIGTERM and a shutdown request from the master (`rosnode kill`) end the node as SIGINT
    does: exit code 0, map and weights saved, and the saves reported on its console;
  - a full disk (a file-size limit) when saving the map and the weights, by service and on
    shutdown: each failure answered or reported, the files of an earlier run left as they were.

Runs with Debian's /usr/bin/python3 (rospy, rosbag); waits use wall-clock time.
"""
import copy
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import unittest

import rosnode
import roslib.packages
import rospy
import rostest
from std_srvs.srv import SetBool, Trigger
from tf2_msgs.msg import TFMessage

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mapping_node_check import camera_publishers, load_frames, wait_until  # noqa: E402

PKG = 'adaptive_mvs'
SERVICES = {'save_map': Trigger, 'save_weights': Trigger, 'clear_map': Trigger,
            'reset_adaptation': Trigger, 'set_adaptation': SetBool}


def executable(package, name):
    """The path of a package's executable, found as roslaunch finds a node's."""
    found = roslib.packages.find_node(package, name)
    assert found, 'no executable %s in package %s (is the workspace built and sourced?)' % (
        name, package)
    return [found[0]]


class Caller(object):
    """Calls one service in a loop on its own thread and keeps every outcome."""

    def __init__(self, node, name, pause=0.05):
        self.name = name
        self.full_name = node + '/' + name
        self.kind = SERVICES[name]
        self.pause = pause
        self.lock = threading.Lock()
        self.answers = []      # (wall time, success, message)
        self.errors = []       # (wall time, repr of the exception) of calls that reached it
        self.absent = 0        # attempts while the service was not advertised
        self.stop_flag = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        proxy = None
        while not self.stop_flag and not rospy.is_shutdown():
            if proxy is None:
                try:
                    rospy.wait_for_service(self.full_name, timeout=0.05)
                    proxy = rospy.ServiceProxy(self.full_name, self.kind)
                except rospy.ROSException:
                    with self.lock:
                        self.absent += 1
                    continue
            try:
                res = proxy(True) if self.kind is SetBool else proxy()
                with self.lock:
                    self.answers.append((time.time(), res.success, res.message))
            except (rospy.ServiceException, rospy.ROSException) as e:
                with self.lock:
                    self.errors.append((time.time(), repr(e)))
                proxy = None  # the service went away (or its node): look it up again
            time.sleep(self.pause)

    def stop(self):
        self.stop_flag = True
        self.thread.join(30)

    def snapshot(self):
        with self.lock:
            return list(self.answers), list(self.errors), self.absent


class MappingNodeServicesTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node('mapping_node_services_check')
        cls.out = rospy.get_param('~out')
        os.makedirs(cls.out, exist_ok=True)
        cls.frames, static = load_frames(rospy.get_param('~bag'))
        assert len(cls.frames) >= 12, 'the bag has too few posed frames'
        cls.image_pub, cls.info_pub, cls.tf_pub, cls.tf_static_pub = camera_publishers(static)
        cls.next = 0
        cls.stamp = rospy.Time.now()
        cls.processes = []

    @classmethod
    def tearDownClass(cls):
        for p in cls.processes:
            if p.poll() is None:
                p.kill()
                p.wait()

    # -- helpers ----------------------------------------------------------------------------
    def start(self, args, log_name, raw=False):
        """Starts PACKAGE EXECUTABLE ARGS... (or, with raw, the command line as given)."""
        log = open(os.path.join(self.out, log_name), 'w')
        command = args if raw else executable(args[0], args[1]) + args[2:]
        p = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
        type(self).processes.append(p)
        return p

    def fresh_dir(self, name):
        d = os.path.join(self.out, name)
        shutil.rmtree(d, ignore_errors=True)
        os.makedirs(d)
        return d

    def set_params(self, node, d):
        rospy.set_param(node + '/map_path', os.path.join(d, 'map.ply'))
        rospy.set_param(node + '/weights_path', os.path.join(d, 'weights.pt'))

    def send_frames(self, n, pause=0.4):
        cls = type(self)
        for _ in range(n):
            img, info, tr = (copy.deepcopy(x) for x in cls.frames[cls.next % len(cls.frames)])
            cls.next += 1
            cls.stamp = max(cls.stamp + rospy.Duration(0.5), rospy.Time.now())
            img.header.stamp = info.header.stamp = tr.header.stamp = cls.stamp
            self.tf_pub.publish(TFMessage(transforms=[tr]))
            self.image_pub.publish(img)
            self.info_pub.publish(info)
            time.sleep(pause)

    def map_until_saved(self, node, timeout=180):
        """Frames until ~save_map saves a map (the node maps them)."""
        save_map = rospy.ServiceProxy(node + '/save_map', Trigger)
        end = time.time() + timeout
        while time.time() < end:
            self.send_frames(4)
            res = save_map()
            if res.success:
                return res.message
        self.fail('%s mapped nothing within %d s' % (node, timeout))

    def check_files(self, d, log):
        """The map and weights in d are complete and loadable; no temporary file is left."""
        for name in ('map.ply', 'weights.pt'):
            self.assertTrue(os.path.isfile(os.path.join(d, name)), '%s not saved (%s)' % (name, log))
        out = subprocess.run(executable(PKG, 'amvs') + ['check', os.path.join(d, 'map.ply'),
                              os.path.join(d, 'weights.pt')],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.assertEqual(out.returncode, 0, 'amvs check: ' + out.stdout)
        left = [n for n in os.listdir(d) if '.tmp' in n]
        self.assertEqual(left, [], 'temporary files left in ' + d)

    def check_answers(self, callers, until=None):
        """Every call that reached a service before `until` (wall time) was answered with the
        outcome it should have."""
        for c in callers:
            answers, errors, _ = c.snapshot()
            errors = [e for e in errors if until is None or e[0] < until]
            self.assertEqual(errors, [], '%s: calls that reached the service failed' % c.name)
            for t, success, message in answers:
                if until is not None and t >= until:
                    continue
                if c.name == 'save_map':
                    # Either saved or refused because the map is empty (~clear_map runs too).
                    self.assertTrue(success or 'no points yet' in message, message)
                else:
                    self.assertTrue(success, '%s: %s' % (c.name, message))

    def assert_no_crash_in_log(self, log):
        with open(os.path.join(self.out, log)) as f:
            text = f.read()
        for word in ('terminate called', 'Segmentation fault', 'Aborted', 'core dumped',
                     'pure virtual'):
            self.assertNotIn(word, text, '%s in %s' % (word, log))

    def assert_saved_after(self, d, t, when):
        """Both files in d were written after wall time t (saved on the way out)."""
        for name in ('map.ply', 'weights.pt'):
            self.assertGreater(os.path.getmtime(os.path.join(d, name)), t,
                               '%s not saved %s' % (name, when))

    def stop_callers(self, callers, names):
        for c in callers:
            if c.name in names:
                c.stop()

    def assert_saves_reported(self, log):
        # What the node did with the user's files on the way out is on its console.
        with open(os.path.join(self.out, log)) as f:
            text = f.read()
        self.assertIn(': saved the map (', text, 'the shutdown save of the map was not reported')
        self.assertIn(': saved the adapted weights (', text,
                      'the shutdown save of the weights was not reported')

    def stop_node_and_check(self, name, stop):
        """Starts the node, maps until the map has points, lets `stop(process)` end it, and
        checks the exit code and the files saved on the way out."""
        node = '/' + name
        d = self.fresh_dir(name)
        self.set_params(node, d)
        log = name + '.log'
        p = self.start([PKG, 'mapping', '__name:=' + name, 'image:=/camera/image_raw'], log)
        rospy.wait_for_service(node + '/save_map', timeout=120)
        self.map_until_saved(node)
        # A new weights version, so that the weights are saved too.
        rospy.ServiceProxy(node + '/reset_adaptation', Trigger)()
        time.sleep(0.5)
        t_stop = time.time()
        stop(p)
        self.assertTrue(wait_until(lambda: p.poll() is not None, 90),
                        '%s did not stop within 90 s' % name)
        self.assertEqual(p.returncode, 0, '%s exited with %s (%s)' % (name, p.returncode, log))
        self.assert_no_crash_in_log(log)
        self.check_files(d, log)
        self.assert_saved_after(d, t_stop, 'on shutdown')
        self.assert_saves_reported(log)

    # -- tests (in name order) -------------------------------------------------------------
    def test_00_node_start_and_shutdown_under_service_calls(self):
        node = '/svc_node'
        d = self.fresh_dir('node')
        self.set_params(node, d)
        callers = [Caller(node, name) for name in SERVICES]  # before the node exists
        time.sleep(0.5)
        p = self.start([PKG, 'mapping', '__name:=svc_node', 'image:=/camera/image_raw'], 'node.log')
        # Start-up: every service answers once it is there, while the model loads and the
        # pipeline starts; frames meanwhile.
        self.assertTrue(wait_until(lambda: all(c.snapshot()[0] for c in callers) or
                                   p.poll() is not None, 120), 'services never answered')
        self.assertIsNone(p.poll(), 'the node ended during start-up (node.log)')
        self.send_frames(8)
        self.assertTrue(all(c.snapshot()[2] > 0 for c in callers),
                        'the calls did not start before the services existed')
        # The map must grow, and the weights change, for the shutdown part.
        self.stop_callers(callers, ('clear_map', 'reset_adaptation'))
        self.check_answers(callers)
        self.map_until_saved(node)
        # Shutdown while ~save_map, ~save_weights and ~set_adaptation keep being called.
        time.sleep(1.0)
        t_signal = time.time()
        p.send_signal(signal.SIGINT)
        self.assertTrue(wait_until(lambda: p.poll() is not None, 90),
                        'the node did not stop within 90 s of SIGINT')
        time.sleep(1.0)
        self.stop_callers(callers, SERVICES)
        self.assertEqual(p.returncode, 0, 'the node exited with %s (node.log)' % p.returncode)
        self.assert_no_crash_in_log('node.log')
        self.check_answers(callers, until=t_signal)
        self.check_files(d, 'node.log')
        # save_on_shutdown: both files were written again on the way out (the weights have
        # changed: ~reset_adaptation gives a new version).
        self.assert_saved_after(d, t_signal, 'on shutdown')
        self.assert_saves_reported('node.log')
        # Calls after the signal either were answered (success) or found the service gone.
        for c in callers:
            answers, _, _ = c.snapshot()
            late = [a for a in answers if a[0] >= t_signal and not a[1]]
            self.assertEqual(late, [], '%s answered a failure during shutdown' % c.name)

    def test_01_nodelet_unloaded_under_service_calls(self):
        manager = self.start(['nodelet', 'nodelet', 'manager', '__name:=svc_manager'],
                             'manager.log')
        node = '/svc_nodelet'
        d = self.fresh_dir('nodelet')
        self.set_params(node, d)
        load_args = ['nodelet', 'nodelet', 'load', 'adaptive_mvs/MappingNodelet', 'svc_manager',
                     '__name:=svc_nodelet', 'image:=/camera/image_raw']
        callers = [Caller(node, name) for name in SERVICES]
        loader = self.start(load_args, 'nodelet_load.log')
        self.assertTrue(wait_until(lambda: all(c.snapshot()[0] for c in callers), 120),
                        'the nodelet\'s services never answered')
        self.send_frames(8)
        self.stop_callers(callers, ('clear_map', 'reset_adaptation'))
        self.map_until_saved(node)
        time.sleep(1.0)
        # Unload (the loader unloads its nodelet when it is interrupted) during the calls.
        t_signal = time.time()
        loader.send_signal(signal.SIGINT)
        self.assertTrue(wait_until(lambda: loader.poll() is not None, 90),
                        'the nodelet was not unloaded within 90 s')
        time.sleep(2.0)
        self.assertIsNone(manager.poll(), 'the manager ended when the nodelet was unloaded '
                          '(rc %s, manager.log)' % manager.returncode)
        self.check_answers(callers, until=t_signal)
        self.check_files(d, 'manager.log')
        self.assert_saved_after(d, t_signal, 'when the nodelet was unloaded')
        # The manager is healthy: a second load serves again.
        second = self.start(load_args, 'nodelet_load2.log')
        save_weights = [c for c in callers if c.name == 'save_weights'][0]
        t_second = time.time()
        self.assertTrue(wait_until(lambda: any(a[1] and a[0] > t_second
                                               for a in save_weights.snapshot()[0]), 120),
                        'the second load of the nodelet does not answer')
        self.stop_callers(callers, SERVICES)
        second.send_signal(signal.SIGINT)
        self.assertTrue(wait_until(lambda: second.poll() is not None, 90), 'second unload hangs')
        manager.send_signal(signal.SIGINT)
        self.assertTrue(wait_until(lambda: manager.poll() is not None, 60), 'manager hangs')
        self.assertEqual(manager.returncode, 0, 'the manager exited with %s' % manager.returncode)
        self.assert_no_crash_in_log('manager.log')

    def test_02_sigterm_saves_like_sigint(self):
        # kill, systemd and docker stop send SIGTERM.
        self.stop_node_and_check('svc_term', lambda p: p.send_signal(signal.SIGTERM))

    def test_03_shutdown_request_from_the_master_saves(self):
        # `rosnode kill`: roscpp shuts down by itself; the saves are still made and reported.
        self.stop_node_and_check('svc_kill', lambda p: rosnode.kill_nodes(['/svc_kill']))

    def test_04_full_disk_when_saving_the_map_and_weights(self):
        # A "disk" that holds 50 kB per file (prlimit --fsize): the map and the weights do not
        # fit. Files of an earlier run at both paths must stay as they were, through ~save_map,
        # ~save_weights and the saves on shutdown, each failure answered or reported.
        name, node = 'svc_full', '/svc_full'
        d = self.fresh_dir(name)
        self.set_params(node, d)
        earlier_map = b'ply\nformat binary_little_endian 1.0\nelement vertex 0\nend_header\n'
        earlier_weights = b'not read: only compared'
        with open(os.path.join(d, 'map.ply'), 'wb') as f:
            f.write(earlier_map)
        with open(os.path.join(d, 'weights.pt'), 'wb') as f:
            f.write(earlier_weights)
        log = name + '.log'
        p = self.start(['prlimit', '--fsize=50000'] + executable(PKG, 'mapping') +
                       ['__name:=' + name, 'image:=/camera/image_raw'], log, raw=True)
        rospy.wait_for_service(node + '/save_map', timeout=120)
        save_map = rospy.ServiceProxy(node + '/save_map', Trigger)
        end, res = time.time() + 180, None
        while time.time() < end:
            self.send_frames(4)
            res = save_map()
            if 'no points yet' not in res.message:
                break
        self.assertIsNotNone(res)
        self.assertFalse(res.success, res.message)
        self.assertIn('could not save the map', res.message)
        self.assertIn(os.path.join(d, 'map.ply'), res.message)
        res = rospy.ServiceProxy(node + '/save_weights', Trigger)()
        self.assertFalse(res.success, res.message)
        self.assertIn('could not save the weights', res.message)
        rospy.ServiceProxy(node + '/reset_adaptation', Trigger)()  # weights changed: saved on exit
        p.send_signal(signal.SIGINT)
        self.assertTrue(wait_until(lambda: p.poll() is not None, 90), 'the node did not stop')
        self.assertEqual(p.returncode, 0, 'exit code %s (%s)' % (p.returncode, log))
        self.assert_no_crash_in_log(log)
        with open(os.path.join(d, 'map.ply'), 'rb') as f:
            self.assertEqual(f.read(), earlier_map, 'the earlier map was replaced')
        with open(os.path.join(d, 'weights.pt'), 'rb') as f:
            self.assertEqual(f.read(), earlier_weights, 'the earlier weights were replaced')
        self.assertEqual([n for n in os.listdir(d) if '.tmp' in n], [], 'temporary files left')
        with open(os.path.join(self.out, log)) as f:
            text = f.read()
        self.assertIn('could not save the map on shutdown', text)
        self.assertIn('could not save the weights on shutdown', text)


if __name__ == '__main__':
    rostest.rosrun(PKG, 'mapping_node_services_check', MappingNodeServicesTest, sys.argv)
