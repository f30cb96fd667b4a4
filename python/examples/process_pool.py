#!/usr/bin/env python3
"""harrier.detect over a folder of images with a process pool.

    python3 python/examples/process_pool.py data/images --workers 2 --threshold 5000

Prints one JSON line per image ({"image", "width", "height", "corners"}) in name order, and
with --out FILE.npz saves every image's corner array (harrier.CORNER_DTYPE) under its name.
A process pool suits work that holds the GIL around the detector (decoding, your own
numpy); for the detector alone a thread pool scales too (the GIL is released while it runs).
"""

import argparse
import json
import os
import pathlib
from concurrent.futures import ProcessPoolExecutor

import numpy as np

import harrier

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".pgm", ".ppm"}


def corners_of(job):
    path, settings = job
    img = harrier.read_image(path)
    return path, img.shape, harrier.detect(img, **settings)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=pathlib.Path)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--threshold", type=int, default=harrier.DEFAULT_THRESHOLD)
    ap.add_argument("--k", type=float, default=0.04)
    ap.add_argument("--out", type=pathlib.Path, help="save the corner arrays to this .npz")
    args = ap.parse_args()
    paths = sorted(p for p in args.folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not paths:
        raise SystemExit(f"{args.folder}: no images ({', '.join(sorted(IMAGE_SUFFIXES))})")
    settings = {"threshold": args.threshold, "k": args.k}
    arrays = {}
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for path, (h, w), corners in pool.map(corners_of, [(p, settings) for p in paths]):
            print(json.dumps({"image": path.name, "width": w, "height": h, "corners": len(corners)}))
            arrays[path.name] = corners
    if args.out:
        np.savez(args.out, **arrays)


if __name__ == "__main__":
    main()
