"""Times Ultralytics' own `predict` over a frame sequence, for `cargo bench --bench perception`.

Usage: python ultralytics_predict.py MODEL.onnx FRAME_DIR [PASSES]

Runs `YOLO(MODEL).predict(...)` (which uses onnxruntime for an .onnx file) on every image of
FRAME_DIR in name order, as a stream, the way a user runs it on a folder: Ultralytics reads
each file with OpenCV, letterboxes, runs the network, decodes and applies NMS. One frame is
predicted first to load the session (not timed), then each pass over the sequence is timed
whole. Prints one JSON object: frames, the seconds of each pass, the median frames per second,
and the people found in the last pass.

It needs `ultralytics` (and so torch), which the project's venv and CI do not have: the
benchmark runs it only from a separate venv (see docs/performance.md).
"""
import json
import os
import statistics
import sys
import time

os.environ.setdefault("YOLO_OFFLINE", "1")  # no update checks or downloads during the timing

from ultralytics import YOLO  # noqa: E402


def main():
    if len(sys.argv) < 3:
        sys.exit("usage: ultralytics_predict.py MODEL.onnx FRAME_DIR [PASSES]")
    model_path, frame_dir = sys.argv[1], sys.argv[2]
    passes = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    frames = sorted(
        os.path.join(frame_dir, f) for f in os.listdir(frame_dir) if f.lower().endswith((".jpg", ".jpeg", ".png"))
    )
    if not frames:
        sys.exit(f"no .jpg or .png frames in {frame_dir}")
    model = YOLO(model_path, task="pose")
    args = dict(imgsz=640, conf=0.25, iou=0.7, device="cpu", verbose=False, save=False)
    model.predict(frames[0], **args)  # loads the ONNX Runtime session
    seconds = []
    people = 0
    for _ in range(passes):
        people = 0
        start = time.perf_counter()
        for result in model.predict(frames, stream=True, **args):
            people += len(result.boxes)
        seconds.append(time.perf_counter() - start)
    print(
        json.dumps(
            {
                "frames": len(frames),
                "seconds": seconds,
                "fps": len(frames) / statistics.median(seconds),
                "people": people,
                "ultralytics": __import__("ultralytics").__version__,
            }
        )
    )


if __name__ == "__main__":
    main()
