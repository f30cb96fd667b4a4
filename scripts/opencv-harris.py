#!/usr/bin/env python3
"""Real OpenCV's Harris, for sim-backend/tests/opencv_style.rs and `harrier bench`'s opencv row.

    scripts/opencv-harris.py IN.pgm K QUALITY OUT_PREFIX

writes OUT_PREFIX.f32 (cv2.cornerHarris(img, 5, 7, K), row-major little-endian float32,
BORDER_REFLECT_101) and OUT_PREFIX.txt (one corner a line, "xi yi x y": the peaks where
R == dilate(R, 5x5) and R > QUALITY * max R, then cv2.cornerSubPix with a 5x5 half window,
no zero zone, 40 iterations or 0.001 px).

    scripts/opencv-harris.py --bench K QUALITY THREADS,... WARMUP REPEATS < FRAMES

times the same recipe on frames read from stdin (each: width and height as little-endian
u32, then the 8-bit pixels), per thread count (cv2.setNumThreads): WARMUP untimed passes,
REPEATS timed ones; prints JSON: the OpenCV version, each pass's seconds and every frame's
seconds per thread count, and each frame's corners [x, y, R]. Needs opencv-python-headless
(scripts/setup.sh).

    scripts/opencv-harris.py --gftt MAX QUALITY MIN_DISTANCE < FRAMES

prints JSON: the OpenCV version and each frame's cv2.goodFeaturesToTrack(img, MAX, QUALITY,
MIN_DISTANCE) corners [x, y] (its defaults otherwise: 3x3 blocks, the smaller eigenvalue),
for `harrier bench`'s vo section.
"""

import json
import struct
import sys
import time

import cv2
import numpy as np


def harris(img, k, quality):
    """The response map, the peaks' integer positions and their cornerSubPix refinement."""
    r = cv2.cornerHarris(img, 5, 7, k, borderType=cv2.BORDER_REFLECT_101)
    peak = cv2.dilate(r, np.ones((5, 5), np.uint8))
    ys, xs = np.nonzero((r == peak) & (r > quality * r.max()))
    ref = np.zeros((0, 2), np.float32)
    if len(xs):
        pts = np.stack([xs, ys], axis=1).astype(np.float32).reshape(-1, 1, 2)
        crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 40, 0.001)
        ref = cv2.cornerSubPix(img, pts.copy(), (5, 5), (-1, -1), crit).reshape(-1, 2)
    return r, xs, ys, ref


def read_frames(stream):
    frames = []
    while head := stream.read(8):
        w, h = struct.unpack("<II", head)
        frames.append(np.frombuffer(stream.read(w * h), np.uint8).reshape(h, w))
    return frames


def bench(k, quality, threads, warmup, repeats):
    frames = read_frames(sys.stdin.buffer)
    timed = {}
    for t in threads:
        cv2.setNumThreads(t)
        for _ in range(warmup):
            for img in frames:
                harris(img, k, quality)
        runs, per_frame = [], []
        for _ in range(repeats):
            start = time.perf_counter()
            for img in frames:
                t0 = time.perf_counter()
                harris(img, k, quality)
                per_frame.append(time.perf_counter() - t0)
            runs.append(time.perf_counter() - start)
        timed[str(t)] = {"run_s": runs, "frame_s": per_frame}
    corners = []
    for img in frames:
        r, xs, ys, ref = harris(img, k, quality)
        corners.append([[float(x), float(y), float(r[yi, xi])] for (x, y), xi, yi in zip(ref, xs, ys)])
    json.dump({"version": cv2.__version__, "timed": timed, "corners": corners}, sys.stdout)


def gftt(max_corners, quality, min_distance):
    corners = []
    for img in read_frames(sys.stdin.buffer):
        pts = cv2.goodFeaturesToTrack(img, max_corners, quality, min_distance)
        corners.append([] if pts is None else pts.reshape(-1, 2).astype(float).tolist())
    json.dump({"version": cv2.__version__, "corners": corners}, sys.stdout)


def main():
    if sys.argv[1] == "--gftt":
        gftt(int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]))
        return
    if sys.argv[1] == "--bench":
        k, quality = float(sys.argv[2]), float(sys.argv[3])
        threads = [int(t) for t in sys.argv[4].split(",")]
        bench(k, quality, threads, int(sys.argv[5]), int(sys.argv[6]))
        return
    src, k, quality, out = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
    img = cv2.imread(src, cv2.IMREAD_UNCHANGED)
    if img is None or img.dtype != np.uint8 or img.ndim != 2:
        sys.exit(f"{src}: not an 8-bit grey image")
    r, xs, ys, ref = harris(img, k, quality)
    r.astype("<f4").tofile(out + ".f32")
    with open(out + ".txt", "w") as f:
        for (xi, yi), (x, y) in zip(zip(xs, ys), ref):
            f.write(f"{xi} {yi} {x:.6f} {y:.6f}\n")


if __name__ == "__main__":
    main()
