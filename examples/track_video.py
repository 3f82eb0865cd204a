"""Drive a trained model with a video file (or a camera) through the Controller API.

    python examples/track_video.py VIDEO_OR_CAMERA_INDEX RUN_DIR [--out commands.csv]

Each frame is converted to grey and resized to the model's 320x240 (a real eye
should keep the focal length near 257 px at that size: about a 64 degree
horizontal field of view). The command printed for frame k is the velocity
(deg/s) the eye should hold between frames k+1 and k+2 (paper eq. 9). A video
cannot move, so this shows the model's response to the motion in the footage,
not closed-loop pursuit; on a robot, send each command to the eye's velocity
controller instead.
"""

from __future__ import annotations

import argparse
import csv
import sys

import cv2

from pursuit import Controller


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("source", help="video file, or a camera index such as 0")
    p.add_argument("run", help="run directory or checkpoint")
    p.add_argument("--out", help="write frame, v_pan, v_tilt to this CSV")
    args = p.parse_args(argv)

    ctrl = Controller.load(args.run)
    height, width = ctrl.shape
    cap = cv2.VideoCapture(int(args.source) if args.source.isdigit() else args.source)
    if not cap.isOpened():
        print(f"cannot open video {args.source}", file=sys.stderr)
        return 2
    rows = []
    ctrl.reset()
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
        grey = cv2.resize(grey, (width, height), interpolation=cv2.INTER_AREA)
        v_pan, v_tilt = ctrl.step(grey)
        rows.append((len(rows), v_pan, v_tilt))
        print(f"frame {rows[-1][0]:5d}: v_pan {v_pan:+6.1f}  v_tilt {v_tilt:+6.1f} deg/s")
    if args.out:
        with open(args.out, "w", newline="") as f:
            csv.writer(f).writerows([("frame", "v_pan", "v_tilt"), *rows])
    return 0


if __name__ == "__main__":
    sys.exit(main())
