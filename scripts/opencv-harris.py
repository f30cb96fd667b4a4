#!/usr/bin/env python3
"""Real OpenCV's Harris on one 8-bit PGM, for sim-backend/tests/opencv_style.rs.

    scripts/opencv-harris.py IN.pgm K QUALITY OUT_PREFIX

writes OUT_PREFIX.f32 (cv2.cornerHarris(img, 5, 7, K), row-major little-endian float32,
BORDER_REFLECT_101) and OUT_PREFIX.txt (one corner a line, "xi yi x y": the peaks where
R == dilate(R, 5x5) and R > QUALITY * max R, then cv2.cornerSubPix with a 5x5 half window,
no zero zone, 40 iterations or 0.001 px). Needs opencv-python-headless (scripts/setup.sh).
"""

import sys

import cv2
import numpy as np


def main():
    src, k, quality, out = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
    img = cv2.imread(src, cv2.IMREAD_UNCHANGED)
    if img is None or img.dtype != np.uint8 or img.ndim != 2:
        sys.exit(f"{src}: not an 8-bit grey image")
    r = cv2.cornerHarris(img, 5, 7, k, borderType=cv2.BORDER_REFLECT_101)
    r.astype("<f4").tofile(out + ".f32")
    peak = cv2.dilate(r, np.ones((5, 5), np.uint8))
    ys, xs = np.nonzero((r == peak) & (r > quality * r.max()))
    with open(out + ".txt", "w") as f:
        if len(xs):
            pts = np.stack([xs, ys], axis=1).astype(np.float32).reshape(-1, 1, 2)
            crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 40, 0.001)
            ref = cv2.cornerSubPix(img, pts.copy(), (5, 5), (-1, -1), crit).reshape(-1, 2)
            for (xi, yi), (x, y) in zip(zip(xs, ys), ref):
                f.write(f"{xi} {yi} {x:.6f} {y:.6f}\n")


if __name__ == "__main__":
    main()
