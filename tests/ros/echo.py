#!/usr/bin/python3
"""Subscribes with rospy to typed topics and prints each message as one JSON line:
{"topic": ..., "type": ..., "msg": {...}}. The classes come from the generated Python
messages on PYTHONPATH, so the connection itself checks the publisher's MD5 sum.

  echo.py --duration S [--connect-timeout S] [--idle S] TOPIC:pkg/Type [TOPIC:pkg/Type ...]

"ready" is printed once every topic has a connected publisher (or after --connect-timeout):
rospy connects asynchronously, and on a loaded machine the first seconds of messages would
otherwise be lost before the connections exist. With --idle, it exits once no message has
arrived for that long (after the first), having printed all it received: on a loaded machine
the printing lags behind the publishers by seconds, and a fixed stop would cut the queued
messages off. Last comes {"done": true, "cpu": SECONDS, "counts": {TOPIC: N}, "connected": {...}}
(its own CPU time, to tell a starved echo from a stalled one).

The callbacks only queue; one writer thread prints, so a write that stalls (a busy disk)
never holds up rospy's reading of the sockets, where a publisher's short queue would overflow.
"""
import argparse
import importlib
import json
import queue
import resource
import sys
import threading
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
    ap.add_argument("--idle", type=float, default=0.0)
    ap.add_argument("topics", nargs="+")
    a = ap.parse_args()
    rospy.init_node("echo", anonymous=True, disable_signals=True)
    subs = []
    last_arrival = [None]
    counts = {}
    out = queue.Queue()

    def writer():
        while True:
            line = out.get()
            print(line, flush=True)
            out.task_done()

    threading.Thread(target=writer, daemon=True).start()
    for spec in a.topics:
        topic, typ = spec.rsplit(":", 1)
        pkg, name = typ.split("/")
        cls = getattr(importlib.import_module(pkg + ".msg"), name)

        def cb(msg, topic=topic, typ=typ):
            received = time.time()
            last_arrival[0] = received
            counts[topic] = counts.get(topic, 0) + 1
            out.put(json.dumps({"topic": topic, "type": typ, "msg": to_plain(msg), "received": received}))

        subs.append(rospy.Subscriber(topic, cls, cb, queue_size=100))
    deadline = time.time() + a.connect_timeout
    while time.time() < deadline and not all(s.get_num_connections() > 0 for s in subs):
        time.sleep(0.05)
    def connected():
        return {s.name: s.get_num_connections() for s in subs}

    out.put(json.dumps({"ready": True, "connected": connected()}))
    end = time.time() + a.duration
    while time.time() < end:
        if a.idle > 0 and last_arrival[0] is not None and time.time() - last_arrival[0] > a.idle:
            break
        time.sleep(0.1)
    # What arrived, for a failing test to show, after all of it.
    ru = resource.getrusage(resource.RUSAGE_SELF)
    out.put(json.dumps({"done": True, "cpu": ru.ru_utime + ru.ru_stime, "counts": dict(counts),
                        "connected": connected()}))
    out.join()


if __name__ == "__main__":
    sys.exit(main())
