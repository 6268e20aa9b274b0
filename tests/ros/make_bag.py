#!/usr/bin/python3
"""Test bags made and read by ROS's own Python rosbag, for pepper-kit's bag tests.

  make_bag.py write OUT.bag [--compression none|bz2|lz4] [--chunk-threshold BYTES]
      writes std_msgs/String, sensor_msgs/Image and sensor_msgs/CameraInfo messages with known
      contents on three topics (times written slightly out of order, many small chunks), reads
      the bag back, checks it holds what was written, and prints the manifest (below).
  make_bag.py read BAG
      prints the manifest of any bag as rosbag reads it.

The manifest is one JSON object: "connections" (id, topic, type, md5sum, message_definition,
callerid, latching) and "messages" in read_messages order (topic, type, md5sum, secs, nsecs, len,
sha256 of the serialized bytes; the deserialized message re-serializes to the same bytes).
Run with /usr/bin/python3 (Debian's python3-rosbag).
"""

import argparse
import hashlib
import io
import json
import sys

import rosbag
import rospy
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import String

BASE = 1700000000


def text(v):
    return v.decode() if isinstance(v, bytes) else v


def serialize(msg):
    buf = io.BytesIO()
    msg.serialize(buf)
    return buf.getvalue()


def stamp(k):
    return rospy.Time(BASE + k // 100, (k % 100) * 10_000_000 + 7)


def message(k):
    """The k-th message: (topic, msg, connection header or None)."""
    t = stamp(k)
    kind = k % 4
    if kind in (0, 2):
        return "/chatter", String(data="hello pepper %d" % k), {"callerid": "/talker", "latching": "1"}
    if kind == 1:
        img = Image()
        img.header.seq = k
        img.header.stamp = t
        img.header.frame_id = "camera_color_optical_frame"
        img.height, img.width, img.encoding, img.is_bigendian = 6, 8, "rgb8", 0
        img.step = 8 * 3
        img.data = bytes((k * 7 + i) % 256 for i in range(6 * 8 * 3))
        return "/camera/color/image_raw", img, None
    info = CameraInfo()
    info.header.seq = k
    info.header.stamp = t
    info.header.frame_id = "camera_color_optical_frame"
    info.height, info.width = 480, 640
    info.distortion_model = "plumb_bob"
    info.D = [0.1, -0.2, 0.001, 0.002, 0.0]
    info.K = [615.0 + k, 0.0, 320.5, 0.0, 615.5, 240.25, 0.0, 0.0, 1.0]
    info.R = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    info.P = [615.0, 0.0, 320.5, 0.0, 0.0, 615.5, 240.25, 0.0, 0.0, 0.0, 1.0, 0.0]
    return "/camera/color/camera_info", info, None


def manifest(path):
    with rosbag.Bag(path) as bag:
        conns = [
            {
                "id": c.id,
                "topic": c.topic,
                "type": c.datatype,
                "md5sum": c.md5sum,
                "message_definition": text(c.msg_def),
                "callerid": text(c.header.get("callerid")) if c.header.get("callerid") is not None else None,
                "latching": text(c.header.get("latching", "0")) == "1",
            }
            for c in sorted(bag._connections.values(), key=lambda c: c.id)
        ]
        raws = list(bag.read_messages(raw=True))
        msgs = list(bag.read_messages())
    messages = []
    for (topic, raw, t), (topic2, msg, t2) in zip(raws, msgs):
        datatype, data, md5sum = raw[0], raw[1], raw[2]
        assert topic == topic2 and t == t2, "raw and deserialized reads disagree"
        assert serialize(msg) == bytes(data), "%s at %s does not re-serialize to its bytes" % (topic, t)
        messages.append(
            {
                "topic": topic,
                "type": datatype,
                "md5sum": md5sum,
                "secs": t.secs,
                "nsecs": t.nsecs,
                "len": len(data),
                "sha256": hashlib.sha256(bytes(data)).hexdigest(),
            }
        )
    return {"connections": conns, "messages": messages}


def write(path, compression, chunk_threshold, count):
    written = []
    with rosbag.Bag(path, "w", compression=compression, chunk_threshold=chunk_threshold) as bag:
        for i in range(count):
            k = i ^ 1  # pairs swapped: 1, 0, 3, 2, ... so chunks overlap in time
            topic, msg, conn_header = message(k)
            if conn_header is not None:
                # a full connection header, as a recorded publisher's (callerid, latching)
                conn_header = dict(
                    conn_header, topic=topic, type=msg._type, md5sum=msg._md5sum, message_definition=msg._full_text
                )
            bag.write(topic, msg, stamp(k), connection_header=conn_header)
            written.append((stamp(k), topic, hashlib.sha256(serialize(msg)).hexdigest()))
    m = manifest(path)
    got = [(rospy.Time(x["secs"], x["nsecs"]), x["topic"], x["sha256"]) for x in m["messages"]]
    assert got == sorted(written), "rosbag does not read back what it wrote"
    return m


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    w = sub.add_parser("write")
    w.add_argument("out")
    w.add_argument("--compression", default="none", choices=["none", "bz2", "lz4"])
    w.add_argument("--chunk-threshold", type=int, default=2048)
    w.add_argument("--count", type=int, default=320)
    r = sub.add_parser("read")
    r.add_argument("bag")
    a = p.parse_args()
    m = write(a.out, a.compression, a.chunk_threshold, a.count) if a.cmd == "write" else manifest(a.bag)
    json.dump(m, sys.stdout)
    print()


if __name__ == "__main__":
    main()
