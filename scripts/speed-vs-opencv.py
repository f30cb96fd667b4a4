#!/usr/bin/env python3
"""The bit-exact model against OpenCV's Harris, side by side in one run (issue 12).

On the same 1241x376 frames (every photo in data/images scaled to 1241 px wide and
centre-cropped to 376 rows, as data/images/wide_sail_1241x376.png is), one thread each:

- OpenCV: cv2.cornerHarris(blockSize=5, ksize=7, k=0.04) and a 5x5 dilation NMS
  (corner iff R == dilate(R) and R > 0.01 max R), the usual OpenCV recipe;
- harrier: `harrier run --raw 1241x376 --threads 1` on a raw file of the same frames, end to
  end (reading, the model, JSON lines), its own frames/s figure;
- the model alone: harrier_sim::model::run_frame via `harrier-sim --example speed`;
- `harrier run --threads 2` beside `--threads 1`: how the runtime scales on two cores.

The three alternate round by round (so that a load change on a shared machine hits all of
them alike) and the medians of the rounds give the ratios. Usage:

    scripts/speed-vs-opencv.py [--rounds 7] [--json]

`--json` prints one JSON object (the figures harrier bench reports). Needs numpy and
opencv-python-headless (scripts/setup.sh installs them) and builds the release binaries.
"""

import argparse
import glob
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

import cv2
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
W, H = 1241, 376
REPEAT = 5


def frames():
    out = []
    for path in sorted(glob.glob(os.path.join(ROOT, "data/images/*.png"))):
        img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        h, w = img.shape
        if (w, h) != (W, H):
            nh = max(H, round(h * W / w))
            img = cv2.resize(img, (W, nh), interpolation=cv2.INTER_CUBIC)
            top = (nh - H) // 2
            img = img[top : top + H]
        out.append(np.ascontiguousarray(img))
    return out


def opencv_round(imgs):
    """Seconds per frame for OpenCV Harris + 5x5 dilation NMS, and the corner count."""
    kernel = np.ones((5, 5), np.uint8)
    n = 0
    t0 = time.perf_counter()
    for img in imgs:
        r = cv2.cornerHarris(img, 5, 7, 0.04)
        peak = cv2.dilate(r, kernel)
        n += int(np.count_nonzero((r == peak) & (r > 0.01 * r.max())))
    return (time.perf_counter() - t0) / len(imgs), n


def harrier_round(harrier, raw, count, threads=1):
    """Seconds per frame of `harrier run --raw --threads N`, from its own summary line."""
    p = subprocess.run(
        [harrier, "run", "--input", raw, "--raw", f"{W}x{H}", "--threads", str(threads),
         "--out", os.devnull, "--no-progress"],
        capture_output=True, text=True, check=True)
    m = re.search(rf"harrier run: (\d+) frames on sim x{threads} in ([0-9.]+) s", p.stderr)
    if not m or int(m.group(1)) != count:
        sys.exit(f"unexpected harrier run output: {p.stderr}")
    return float(m.group(2)) / count


def model_round(speed, raw):
    """Seconds per frame of the model alone (harrier_sim::model::run_frame)."""
    p = subprocess.run([speed, raw, f"{W}x{H}"], capture_output=True, text=True, check=True)
    m = re.search(r"model: ([0-9.]+) ms a frame", p.stdout)
    if not m:
        sys.exit(f"unexpected speed example output: {p.stdout}")
    return float(m.group(1)) / 1e3


def build():
    env = dict(os.environ)
    target = env.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target"))
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "harrier", "--bin", "harrier"],
                   cwd=ROOT, check=True)
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "harrier-sim", "--example", "speed"],
                   cwd=ROOT, check=True)
    return os.path.join(target, "release/harrier"), os.path.join(target, "release/examples/speed")


def load():
    try:
        return os.getloadavg()[0]
    except OSError:
        return float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    harrier, speed = build()
    imgs = frames()
    load_before = load()
    with tempfile.TemporaryDirectory() as tmp:
        raw = os.path.join(tmp, "frames.raw")
        # harrier run's summary has 10 ms resolution: the file repeats the frames.
        with open(raw, "wb") as f:
            for _ in range(REPEAT):
                for img in imgs:
                    f.write(img.tobytes())
        cv, hr, hr2, md = [], [], [], []
        opencv_round(imgs)  # warm-up: OpenCV's first call allocates
        for _ in range(args.rounds):
            t, corners = opencv_round(imgs)
            cv.append(t)
            hr.append(harrier_round(harrier, raw, REPEAT * len(imgs)))
            md.append(model_round(speed, raw))
            hr2.append(harrier_round(harrier, raw, REPEAT * len(imgs), threads=2))
    res = {
        "frames": len(imgs),
        "size": f"{W}x{H}",
        "rounds": args.rounds,
        "opencv_ms": statistics.median(cv) * 1e3,
        "harrier_run_ms": statistics.median(hr) * 1e3,
        "model_ms": statistics.median(md) * 1e3,
        "harrier_run_2_threads_ms": statistics.median(hr2) * 1e3,
        "opencv_corners": corners,
        "load_average": [round(load_before, 2), round(load(), 2)],
        "cpus": os.cpu_count(),
        "opencv": cv2.__version__,
    }
    res["ratio_harrier_run"] = res["harrier_run_ms"] / res["opencv_ms"]
    res["ratio_model"] = res["model_ms"] / res["opencv_ms"]
    res["scaling_2_threads"] = res["harrier_run_ms"] / res["harrier_run_2_threads_ms"]
    if args.json:
        print(json.dumps(res))
        return
    print(f"{len(imgs)} frames of {W}x{H}, {args.rounds} rounds, one thread each; "
          f"load average {res['load_average'][0]} -> {res['load_average'][1]} on {res['cpus']} CPUs")
    print(f"  OpenCV {cv2.__version__} cornerHarris(5, 7) + 5x5 dilate NMS: {res['opencv_ms']:.2f} ms a frame")
    print(f"  harrier run --raw {W}x{H} --threads 1 (end to end):     {res['harrier_run_ms']:.2f} ms a frame"
          f"  ratio {res['ratio_harrier_run']:.3f}")
    print(f"  harrier-sim model::run_frame alone:                     {res['model_ms']:.2f} ms a frame"
          f"  ratio {res['ratio_model']:.3f}")
    print(f"  harrier run --raw {W}x{H} --threads 2:                  {res['harrier_run_2_threads_ms']:.2f} ms a frame"
          f"  scaling {res['scaling_2_threads']:.2f}x (needs 2 idle cores to mean anything)")


if __name__ == "__main__":
    main()
