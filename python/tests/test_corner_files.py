"""harrier.read_corners on `harrier run --format bin` files (the runtime's own decoder)."""

import json

import numpy as np
import pytest

import harrier
from conftest import SEQ

FRAMES = 5


def test_a_bin_file_is_the_jsonl_of_the_same_run(run_harrier, tmp_path):
    b, j = tmp_path / "c.bin", tmp_path / "c.jsonl"
    for out, fmt in [(b, "bin"), (j, "jsonl")]:
        run_harrier("run", "--backend", "sim", "--limit", FRAMES, "--input", SEQ, "--format", fmt, "--out", out)
    frames = harrier.read_corners(b)
    lines = [json.loads(l) for l in j.read_text().splitlines()]
    assert len(frames) == len(lines) == FRAMES
    files = sorted(SEQ.glob("*.png"))
    for f, line, path in zip(frames, lines, files):
        assert (f["type"], f["outcome"]) == ("frame", "corners")
        assert (f["source"], f["seq"], f["camera"]) == (line["source"], line["seq"], line["camera"])
        assert (f["width"], f["height"], f["detected"]) == (line["width"], line["height"], line["frame"]["detected"])
        assert f["corners"].dtype == harrier.CORNER_DTYPE
        # The file stores f32: positions (1/256 px) are exact, scores rounded to f32.
        want = harrier.detect(harrier.read_image(path))
        assert len(want) > 0
        assert np.array_equal(f["corners"]["x"], want["x"])
        assert np.array_equal(f["corners"]["y"], want["y"])
        assert np.array_equal(f["corners"]["score"], want["score"].astype(np.float32).astype(np.float64))


def test_bad_files_are_refused_clearly(run_harrier, tmp_path):
    with pytest.raises(FileNotFoundError):
        harrier.read_corners(tmp_path / "missing.bin")
    other = tmp_path / "other.bin"
    other.write_bytes(b"PNG not a corner file")
    with pytest.raises(ValueError, match="not a readable harrier corner file"):
        harrier.read_corners(other)
    good = tmp_path / "c.bin"
    run_harrier("run", "--limit", 2, "--input", SEQ, "--format", "bin", "--out", good)
    cut = tmp_path / "cut.bin"
    cut.write_bytes(good.read_bytes()[:-7])
    with pytest.raises(ValueError, match="truncated"):
        harrier.read_corners(cut)
