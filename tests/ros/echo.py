#!/usr/bin/python3
"""Subscribes with rospy to typed topics and prints each message as one JSON line:
{"topic": ..., "type": ..., "msg": {...}}. The classes come from the generated Python
messages on PYTHONPATH, so the connection itself checks the publisher's MD5 sum.

  echo.py --duration S [--connect-timeout S] TOPIC:pkg/Type [TOPIC:pkg/Type ...]

"ready" is printed once every topic has a connected publisher (or after --connect-timeout):
rospy connects asynchronously, and on a loaded machine the first seconds of messages would
otherwise be lost before the connections exist.
"""
import argparse
import importlib
import json
import sys
import time

import rospy
import genpy


def to_plain(v):
    if isinstance(v, genpy.Message):
        return {s: to_plain(getattr(v, s)) for s in v.__slots__}
    if isinstance(v, (genpy.Time, genpy.Duration)):
        return v.to_sec()
    if isinstance(v, (list, tuple)):
        return [to_plain(x) for x in v]
    if isinstance(v, bytes):
        return list(v)
    return v


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--connect-timeout", type=float, default=20.0)
    ap.add_argument("topics", nargs="+")
    a = ap.parse_args()
    rospy.init_node("echo", anonymous=True, disable_signals=True)
    subs = []
    for spec in a.topics:
        topic, typ = spec.rsplit(":", 1)
        pkg, name = typ.split("/")
        cls = getattr(importlib.import_module(pkg + ".msg"), name)

        def cb(msg, topic=topic, typ=typ):
            print(json.dumps({"topic": topic, "type": typ, "msg": to_plain(msg),
                              "received": time.time()}), flush=True)

        subs.append(rospy.Subscriber(topic, cls, cb, queue_size=100))
    deadline = time.time() + a.connect_timeout
    while time.time() < deadline and not all(s.get_num_connections() > 0 for s in subs):
        time.sleep(0.05)
    connected = {s.name: s.get_num_connections() for s in subs}
    print(json.dumps({"ready": True, "connected": connected}), flush=True)
    time.sleep(a.duration)


if __name__ == "__main__":
    sys.exit(main())
