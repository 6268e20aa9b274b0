#!/usr/bin/python3
"""Publishes a RealSense-like camera from a frame folder the Rust tests write, with rospy.

The folder holds meta.json and the raw pixel files it names. Colour and depth of one frame get
the same stamp (rospy.Time.now()), as realsense2_camera does with enable_sync. camera_info is
published with every frame, the depth-to-colour extrinsics once, latched, as the driver does.

  pub_frames.py DIR [--rate HZ] [--count N] [--pause-after N --pause-s S] [--prefix /camera]
                    [--unaligned] [--colour-encoding rgb8|bgr8] [--depth-encoding 16UC1|32FC1]
                    [--garbage N]   (N malformed depth messages, wrong size, first)
"""
import argparse
import json
import os
import struct
import sys
import time

import rospy
from sensor_msgs.msg import CameraInfo, Image


def info_msg(d, frame_id):
    m = CameraInfo()
    m.header.frame_id = frame_id
    m.width, m.height = d["width"], d["height"]
    m.distortion_model = d.get("model", "plumb_bob")
    m.D = d.get("D", [0.0] * 5)
    m.K = d["K"]
    m.R = [1, 0, 0, 0, 1, 0, 0, 0, 1]
    k = d["K"]
    m.P = [k[0], 0, k[2], 0, 0, k[4], k[5], 0, 0, 0, 1, 0]
    return m


def image_msg(w, h, encoding, data, frame_id):
    m = Image()
    m.header.frame_id = frame_id
    m.width, m.height, m.encoding = w, h, encoding
    m.is_bigendian = 0
    m.step = len(data) // h
    m.data = data
    return m


def load_scene(folder, unaligned, colour_encoding, depth_encoding):
    """The scene folder's meta.json, colour bytes (rgb8, bgr8, or the first bytes of the photo in
    the size of a yuv422 image), depth description and depth bytes (16UC1 mm or 32FC1 m)."""
    meta = json.load(open(os.path.join(folder, "meta.json")))
    rgb = open(os.path.join(folder, meta["colour_file"]), "rb").read()
    if colour_encoding == "bgr8":
        b = bytearray(rgb)
        b[0::3], b[2::3] = rgb[2::3], rgb[0::3]
        rgb = bytes(b)
    elif colour_encoding == "yuv422":
        rgb = rgb[: meta["width"] * meta["height"] * 2]
    depth = meta["unaligned" if unaligned else "aligned"]
    metres = struct.unpack("<%df" % (depth["width"] * depth["height"]),
                           open(os.path.join(folder, depth["file"]), "rb").read())
    if depth_encoding == "16UC1":
        depth_bytes = struct.pack("<%dH" % len(metres), *[int(round(m * 1000.0)) if m > 0 else 0 for m in metres])
    else:
        depth_bytes = struct.pack("<%df" % len(metres), *metres)
    return meta, rgb, depth, depth_bytes


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--rate", type=float, default=10.0)
    ap.add_argument("--count", type=int, default=30)
    ap.add_argument("--pause-after", type=int, default=0)
    ap.add_argument("--pause-s", type=float, default=0.0)
    ap.add_argument("--prefix", default="/camera")
    ap.add_argument("--unaligned", action="store_true")
    ap.add_argument("--colour-encoding", default="rgb8")
    ap.add_argument("--depth-encoding", default="16UC1")
    ap.add_argument("--garbage", type=int, default=0)
    a = ap.parse_args()
    meta, rgb, depth, depth_bytes = load_scene(a.dir, a.unaligned, a.colour_encoding, a.depth_encoding)

    rospy.init_node("fake_realsense", anonymous=True, disable_signals=True)
    p = a.prefix
    colour_pub = rospy.Publisher(p + "/color/image_raw", Image, queue_size=2)
    colour_info_pub = rospy.Publisher(p + "/color/camera_info", CameraInfo, queue_size=2, latch=True)
    if a.unaligned:
        from realsense2_camera.msg import Extrinsics
        depth_pub = rospy.Publisher(p + "/depth/image_rect_raw", Image, queue_size=2)
        depth_info_pub = rospy.Publisher(p + "/depth/camera_info", CameraInfo, queue_size=2, latch=True)
        ext_pub = rospy.Publisher(p + "/extrinsics/depth_to_color", Extrinsics, queue_size=1, latch=True)
        e = Extrinsics()
        e.header.frame_id = "depth_to_color_extrinsics"
        e.rotation = meta["extrinsics"]["rotation"]
        e.translation = meta["extrinsics"]["translation"]
        ext_pub.publish(e)
        depth_info_pub.publish(info_msg(depth["info"], "camera_depth_optical_frame"))
    else:
        depth_pub = rospy.Publisher(p + "/aligned_depth_to_color/image_raw", Image, queue_size=2)
    colour_info_pub.publish(info_msg(meta["colour_info"], "camera_color_optical_frame"))
    time.sleep(1.0)  # let subscribers connect
    w, h = meta["width"], meta["height"]
    period = 1.0 / a.rate
    for _ in range(a.garbage):
        # A good colour image with a depth image a third the size its step and height say.
        stamp = rospy.Time.now()
        good = image_msg(w, h, a.colour_encoding, rgb, "camera_color_optical_frame")
        bad = image_msg(depth["width"], depth["height"], a.depth_encoding, depth_bytes[: len(depth_bytes) // 3],
                        "camera_color_optical_frame")
        bad.step = len(depth_bytes) // depth["height"]
        good.header.stamp = bad.header.stamp = stamp
        colour_pub.publish(good)
        depth_pub.publish(bad)
        time.sleep(period)
    sent = 0
    next_t = time.time()
    while sent < a.count and not rospy.is_shutdown():
        if a.pause_after and sent == a.pause_after:
            time.sleep(a.pause_s)
            next_t = time.time()
        stamp = rospy.Time.now()
        c = image_msg(w, h, a.colour_encoding, rgb, "camera_color_optical_frame")
        d = image_msg(depth["width"], depth["height"], a.depth_encoding, depth_bytes,
                      "camera_depth_optical_frame" if a.unaligned else "camera_color_optical_frame")
        c.header.stamp = d.header.stamp = stamp
        colour_pub.publish(c)
        depth_pub.publish(d)
        sent += 1
        print(json.dumps({"sent": sent, "stamp": stamp.to_sec()}), flush=True)
        next_t += period
        time.sleep(max(0.0, next_t - time.time()))
    time.sleep(0.5)


if __name__ == "__main__":
    sys.exit(main())
