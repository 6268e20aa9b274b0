#!/usr/bin/python3
"""Bags of a RealSense-like camera, written by ROS's own Python rosbag, from the scene folder the
Rust tests write (tests/it/ros_scene.rs: meta.json and the raw pixel files it names), and the
reading of `perceive --out-bag`'s bags with the generated message classes.

  scene_bag.py write DIR OUT.bag [--compression none|bz2|lz4] [--count N] [--rate HZ]
                     [--unaligned] [--depth-encoding 16UC1|32FC1] [--colour-encoding rgb8|yuv422]
                     [--no-depth] [--accel X,Y,Z]
      Per frame: colour (and depth, with the same header stamp, 1 ms later in bag time) and the
      colour camera_info; unaligned adds depth/camera_info per frame and the depth-to-colour
      extrinsics once, latched (as realsense2_camera does); --accel adds sensor_msgs/Imu
      messages with that linear acceleration on /camera/accel/sample, five per frame (the
      D435i's accelerometer). Prints {"topics": {topic: count}}.
  scene_bag.py read BAG
      Prints one JSON object: "connections" {topic: {type, md5sum, latching, callerid}},
      "counts" {topic: n}, "fov" (the /humans/fov messages deserialized with the generated
      people_det_msgs class, also checked against rosbag's own classes built from the stored
      definition) and "class_md5" (the generated class's MD5 sum).
Run with /usr/bin/python3 and the generated classes on PYTHONPATH.
"""
import argparse
import json
import sys

import rosbag
import rospy

from pub_frames import image_msg, info_msg, load_scene

BASE = 1700000000


def stamped(msg, stamp):
    msg.header.stamp = stamp
    return msg


def write(a):
    meta, rgb, depth, depth_bytes = load_scene(a.dir, a.unaligned, a.colour_encoding, a.depth_encoding)
    w, h = meta["width"], meta["height"]
    p = "/camera"
    depth_topic = p + ("/depth/image_rect_raw" if a.unaligned else "/aligned_depth_to_color/image_raw")
    depth_frame = "camera_depth_optical_frame" if a.unaligned else "camera_color_optical_frame"
    latched = {"callerid": "/camera/realsense2_camera", "latching": "1"}
    counts = {}

    def put(bag, topic, msg, t, header=None):
        if header is not None:
            header = dict(header, topic=topic, type=msg._type, md5sum=msg._md5sum, message_definition=msg._full_text)
        bag.write(topic, msg, t, connection_header=header)
        counts[topic] = counts.get(topic, 0) + 1

    with rosbag.Bag(a.out, "w", compression=a.compression) as bag:
        t0 = rospy.Time(BASE, 0)
        if a.unaligned:
            from realsense2_camera.msg import Extrinsics
            e = Extrinsics()
            e.header.frame_id = "depth_to_color_extrinsics"
            e.rotation = meta["extrinsics"]["rotation"]
            e.translation = meta["extrinsics"]["translation"]
            put(bag, p + "/extrinsics/depth_to_color", e, t0, latched)
        for i in range(a.count):
            stamp = rospy.Time(BASE, 0) + rospy.Duration.from_sec((i + 1) / a.rate)
            colour_frame = "camera_color_optical_frame"
            put(bag, p + "/color/camera_info", stamped(info_msg(meta["colour_info"], colour_frame), stamp), stamp)
            if a.unaligned:
                put(bag, p + "/depth/camera_info", stamped(info_msg(depth["info"], depth_frame), stamp), stamp)
            put(bag, p + "/color/image_raw", stamped(image_msg(w, h, a.colour_encoding, rgb, colour_frame), stamp), stamp)
            if not a.no_depth:
                d = image_msg(depth["width"], depth["height"], a.depth_encoding, depth_bytes, depth_frame)
                put(bag, depth_topic, stamped(d, stamp), stamp + rospy.Duration(0, 1000000))
            if a.accel:
                from sensor_msgs.msg import Imu
                x, y, z = (float(v) for v in a.accel.split(","))
                for k in range(5):
                    m = Imu()
                    m.header.frame_id = "camera_accel_optical_frame"
                    m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z = x, y, z
                    t = stamp - rospy.Duration.from_sec(k * 0.01)
                    put(bag, p + "/accel/sample", stamped(m, t), t)
    return {"topics": counts}


def read(path):
    from people_det_msgs.msg import HumanDetectionFovArray
    out = {"connections": {}, "counts": {}, "fov": [], "class_md5": HumanDetectionFovArray._md5sum}
    with rosbag.Bag(path) as bag:
        for c in bag._connections.values():
            out["connections"][c.topic] = {
                "type": c.datatype,
                "md5sum": c.md5sum,
                "latching": c.header.get("latching", b"0") in (b"1", "1"),
                "callerid": (c.header.get("callerid") or b"").decode()
                if isinstance(c.header.get("callerid"), bytes) else c.header.get("callerid"),
            }
        for topic, raw, t in bag.read_messages(raw=True):
            out["counts"][topic] = out["counts"].get(topic, 0) + 1
            if topic != "/humans/fov":
                continue
            datatype, data, md5sum = raw[0], raw[1], raw[2]
            assert datatype == "people_det_msgs/HumanDetectionFovArray", datatype
            msg = HumanDetectionFovArray()
            msg.deserialize(data)
            out["fov"].append({
                "time": t.to_sec(),
                "md5sum": md5sum,
                "stamp": msg.header.stamp.to_sec(),
                "frame_id": msg.header.frame_id,
                "people": [{
                    "person_ID": q.person_ID,
                    "position": {"x": q.position.x, "y": q.position.y, "z": q.position.z},
                    "body_orientation": {"x": q.body_orientation.x, "y": q.body_orientation.y,
                                         "z": q.body_orientation.z, "w": q.body_orientation.w},
                } for q in msg.people],
            })
        # rosbag's own classes, generated from the stored definition, read the same messages.
        dynamic = [m for _, m, _ in bag.read_messages(topics=["/humans/fov"])]
        assert len(dynamic) == len(out["fov"])
        for d, f in zip(dynamic, out["fov"]):
            assert d._md5sum == HumanDetectionFovArray._md5sum, d._md5sum
            assert [q.person_ID for q in d.people] == [q["person_ID"] for q in f["people"]]
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    w = sub.add_parser("write")
    for flag, options in [
        ("dir", {}),
        ("out", {}),
        ("--compression", {"default": "none", "choices": ["none", "bz2", "lz4"]}),
        ("--count", {"type": int, "default": 12}),
        ("--rate", {"type": float, "default": 10.0}),
        ("--unaligned", {"action": "store_true"}),
        ("--depth-encoding", {"default": "16UC1", "choices": ["16UC1", "32FC1"]}),
        ("--colour-encoding", {"default": "rgb8", "choices": ["rgb8", "bgr8", "yuv422"]}),
        ("--no-depth", {"action": "store_true"}),
        ("--accel", {"default": None}),
    ]:
        w.add_argument(flag, **options)
    r = sub.add_parser("read")
    r.add_argument("bag")
    a = ap.parse_args()
    json.dump(write(a) if a.cmd == "write" else read(a.bag), sys.stdout)
    print()


if __name__ == "__main__":
    sys.exit(main())
