#!/usr/bin/env python3
"""package.xml declares every dependency that the code includes and the scripts import: each
include prefix of src/, include/ and test/ and each module the Python tools import maps to a
rosdep key, which must be a build, exec or test dependency of the package."""
import os
import re
import sys
import unittest

try:
    from catkin_pkg.package import parse_package
except ImportError as e:
    print(f"package_deps_test: skipped, this Python lacks {e.name} (python3-catkin-pkg)")
    sys.exit(77)

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
# Include prefixes (the first path component of #include <...>) and their rosdep keys. A prefix
# missing here fails the test: add it with its key, and the key to package.xml.
INCLUDES = {
    'opencv2': 'libopencv-dev', 'torch': 'libtorch-dev', 'ATen': 'libtorch-dev',
    'c10': 'libtorch-dev', 'Eigen': 'eigen', 'CLI': 'libcli11-dev',
    'nlohmann': 'nlohmann-json3-dev', 'pcl': 'libpcl-all-dev', 'boost': 'boost',
    'yaml-cpp': 'yaml-cpp', 'gtest': 'gtest', 'ros': 'roscpp', 'xmlrpcpp': 'roscpp',
    'gloo': 'libgloo-dev', 'benchmark': None, 'sys': None, 'netinet': None, 'arpa': None,
    'adaptive_mvs': None, 'linux': None, 'fuzzer': None,
}
ROS_PACKAGES = {'sensor_msgs', 'rosbag', 'geometry_msgs', 'tf2_ros', 'tf2_msgs', 'tf2',
                'std_srvs', 'image_transport', 'std_msgs', 'pluginlib', 'nodelet', 'nav_msgs',
                'diagnostic_msgs', 'cv_bridge', 'tf2_geometry_msgs', 'rospy', 'rostest',
                'rosgraph_msgs', 'rosnode', 'roslib'}
# Python modules the scripts import: third-party ones and their keys; the standard library
# and the project's own modules need none.
PYTHON = {'numpy': 'python3-numpy', 'matplotlib': 'python3-matplotlib', 'PIL': 'python3-pil',
          'catkin_pkg': None, 'adaptive_mvs': None, 'pfm_io': None, 'mapping_node_check': None,
          # Optional tools that say what they need and fail with a message without it: the
          # user's own PyTorch (import_mvsnet_pytorch.py), SciPy for a one-time DTU conversion,
          # PyQt5 only to redraw the rviz layout.
          'torch': None, 'scipy': None, 'PyQt5': None}
STDLIB = set(getattr(sys, 'stdlib_module_names', ())) | {
    'argparse', 'csv', 'json', 'math', 'os', 'sys', 'time', 'threading', 'subprocess',
    'tempfile', 'signal', 'shutil', 're', 'glob', 'copy', 'unittest', 'collections', 'struct',
    'statistics', 'itertools', 'functools', 'pathlib', 'datetime', 'io', 'random', 'textwrap'}
INCLUDE = re.compile(r'^\s*#\s*include\s*<([A-Za-z0-9_\-]+)/')
IMPORT = re.compile(r'^\s*(?:import|from)\s+([A-Za-z0-9_]+)')


def declared():
    p = parse_package(os.path.join(ROOT, 'package.xml'))
    deps = p.build_depends + p.exec_depends + p.test_depends + p.buildtool_depends
    return {d.name for d in deps}


def sources(folders, suffixes):
    for folder in folders:
        for base, _, files in os.walk(os.path.join(ROOT, folder)):
            for f in files:
                if f.endswith(suffixes):
                    yield os.path.join(base, f)


class PackageDepsTest(unittest.TestCase):
    def test_every_include_and_import_is_declared(self):
        have = declared()
        missing, unknown = set(), set()

        def check(folders, extensions, pattern, skip, table, usage):
            for path in sources(folders, extensions):
                with open(path, errors='replace') as f:
                    for line in f:
                        m = pattern.match(line)
                        if not m or m.group(1) in skip:
                            continue
                        name = m.group(1)
                        key = name if name in ROS_PACKAGES else table.get(name, '?')
                        where = os.path.relpath(path, ROOT)
                        if key == '?':
                            unknown.add('%s (%s)' % (name, where))
                        elif key and key not in have:
                            missing.add('%s for %s in %s' % (key, usage % name, where))

        check(('src', 'include', 'test'), ('.h', '.hpp', '.cpp'), INCLUDE, (), INCLUDES,
              '<%s/...>')
        check(('scripts', 'test/ros'), ('.py',), IMPORT, STDLIB, PYTHON, 'import %s')
        self.assertFalse(unknown, 'includes / imports with no known rosdep key (add them to '
                         'this test and to package.xml): ' + ', '.join(sorted(unknown)))
        self.assertFalse(missing, 'package.xml lacks: ' + '; '.join(sorted(missing)))


if __name__ == '__main__':
    unittest.main()
