#!/usr/bin/env python3
"""Calls a mapping node's ~save_map and ~save_weights one after the other, as fast as they
answer, until the node goes away; prints one line per answer. scripts/crash_safety.sh kills the
node under it at random moments.
    /usr/bin/python3 scripts/save_client.py [NODE]       (default /adaptive_mvs)
"""
import sys

import rospy
from std_srvs.srv import Trigger


def main():
    node = sys.argv[1] if len(sys.argv) > 1 else '/adaptive_mvs'
    rospy.init_node('save_client', anonymous=True, disable_signals=True)
    rospy.wait_for_service(node + '/save_weights', timeout=120)
    calls = [(name, rospy.ServiceProxy(node + '/' + name, Trigger))
             for name in ('save_map', 'save_weights')]
    i = 0
    while True:
        name, call = calls[i % 2]
        try:
            res = call()
        except (rospy.ServiceException, rospy.ROSException) as e:  # the node went away
            print('%s: no answer (%s)' % (name, e), flush=True)
            return
        print('%s: %s %s' % (name, 'saved' if res.success else 'failed', res.message),
              flush=True)
        i += 1


if __name__ == '__main__':
    main()
