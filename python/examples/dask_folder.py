#!/usr/bin/env python3
"""harrier.detect over a folder of images with Dask, on one machine or a cluster.

Dask is not a dependency of harrier: install it first,

    python3 -m pip install "dask[distributed]"

then

    python3 python/examples/dask_folder.py data/images                    # local processes
    python3 python/examples/dask_folder.py data/images --scheduler HOST:8786   # a cluster

Every worker needs `harrier` installed (pip install ./python) and the images at the same
path (a shared file system). Prints one JSON line per image and the total.
"""

import argparse
import json
import pathlib

import harrier

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".pgm", ".ppm"}


def count(path, threshold):
    return path.name, len(harrier.detect(harrier.read_image(path), threshold=threshold))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=pathlib.Path)
    ap.add_argument("--scheduler", help="a dask.distributed scheduler address (default: local processes)")
    ap.add_argument("--threshold", type=int, default=harrier.DEFAULT_THRESHOLD)
    args = ap.parse_args()
    try:
        import dask
    except ImportError:
        raise SystemExit('this example needs Dask: python3 -m pip install "dask[distributed]"')
    paths = sorted(p for p in args.folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    tasks = [dask.delayed(count)(p, args.threshold) for p in paths]
    if args.scheduler:
        from dask.distributed import Client

        with Client(args.scheduler):
            results = dask.compute(*tasks)
    else:
        results = dask.compute(*tasks, scheduler="processes")
    for name, n in results:
        print(json.dumps({"image": name, "corners": n}))
    print(json.dumps({"images": len(results), "corners": sum(n for _, n in results)}))


if __name__ == "__main__":
    main()
