"""The process-pool example, run as a user runs it."""

import json
import subprocess
import sys

import numpy as np

import harrier
from conftest import IMAGES, ROOT, photos


def test_the_process_pool_example_gives_detects_corners(tmp_path):
    out = tmp_path / "c.npz"
    r = subprocess.run(
        [sys.executable, str(ROOT / "python/examples/process_pool.py"), str(IMAGES), "--workers", "2", "--out", str(out)],
        capture_output=True, text=True, timeout=300,
    )
    assert r.returncode == 0, r.stderr
    lines = [json.loads(l) for l in r.stdout.splitlines()]
    assert [l["image"] for l in lines] == [p.name for p in photos()]
    saved = np.load(out)
    for line, path in zip(lines, photos()):
        want = harrier.detect(harrier.read_image(path))
        assert line["corners"] == len(want)
        assert np.array_equal(saved[path.name], want)
