#!/usr/bin/python3
"""Publishes naoqi_driver-like /joint_states with rospy: HeadYaw = A sin(2 pi t / P) at the
message's own stamp t (rospy.Time.now(), seconds since the epoch), HeadPitch 0, among other
joints, at --rate Hz once a subscriber is connected; first --bad messages without the head's
joints (as a second publisher of wheel joints would send).

  pub_joints.py [--rate 15] [--duration S] [--amplitude-deg 30] [--period-s 6] [--bad N]
"""
import argparse
import json
import math
import sys
import time

import rospy
from sensor_msgs.msg import JointState


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rate", type=float, default=15.0)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--amplitude-deg", type=float, default=30.0)
    ap.add_argument("--period-s", type=float, default=6.0)
    ap.add_argument("--bad", type=int, default=0)
    a = ap.parse_args()
    rospy.init_node("fake_naoqi_driver", anonymous=True, disable_signals=True)
    pub = rospy.Publisher("/joint_states", JointState, queue_size=20)
    # The --bad messages count only if the node hears them: wait for its subscription (a
    # message published before it connects is lost, as in any ROS graph).
    wait_until = time.time() + 30
    while pub.get_num_connections() == 0 and time.time() < wait_until:
        time.sleep(0.05)
    time.sleep(0.2)
    end = time.time() + a.duration
    sent = 0
    while time.time() < end and not rospy.is_shutdown():
        m = JointState()
        m.header.stamp = rospy.Time.now()
        t = m.header.stamp.to_sec()
        if sent < a.bad:
            m.name, m.position = ["WheelFL", "WheelFR", "WheelB"], [0.0, 0.0, 0.0]
        else:
            yaw = math.radians(a.amplitude_deg) * math.sin(2 * math.pi * t / a.period_s)
            m.name = ["KneePitch", "HipPitch", "HipRoll", "HeadYaw", "HeadPitch", "LShoulderPitch"]
            m.position = [0.0, -0.05, 0.0, yaw, 0.0, 1.5]
        pub.publish(m)
        sent += 1
        time.sleep(1.0 / a.rate)
    print(json.dumps({"sent": sent}), flush=True)


if __name__ == "__main__":
    sys.exit(main())
