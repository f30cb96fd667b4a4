"""harrier.Model: buffers kept between frames, settings and inputs checked."""

import numpy as np
import pytest

import harrier
from conftest import photos


def pattern(h, w, seed):
    rng = np.random.default_rng(seed)
    blocks = rng.integers(0, 256, size=(h // 4 + 1, w // 4 + 1), dtype=np.uint8)
    return np.ascontiguousarray(np.kron(blocks, np.ones((4, 4), np.uint8))[:h, :w])


def test_one_model_through_changing_sizes_is_a_fresh_model_each_frame():
    frames = [pattern(h, w, i) for i, (h, w) in enumerate([(376, 1241), (64, 64), (300, 17), (16, 2048), (40, 1241)])]
    frames.append(harrier.read_image(photos()[0]))
    model = harrier.Model(threshold=100)
    total = 0
    for i, f in enumerate(frames):
        got = model.detect(f)
        want = harrier.Model(threshold=100).detect(f)
        assert np.array_equal(got, want), f.shape
        assert model.last_frame["frame"] == i
        total += len(got)
    assert total > 0


def test_a_strided_view_is_its_copy():
    img = harrier.read_image(photos()[1])
    view = img[::2, 1::3]
    assert not view.flags.c_contiguous
    assert np.array_equal(harrier.detect(view), harrier.detect(view.copy()))
    assert np.array_equal(harrier.detect(np.asfortranarray(img)), harrier.detect(img))


def test_the_end_of_frame_record_says_overflow():
    img = harrier.read_image(photos()[2])
    m = harrier.Model(threshold=0, max_corners=10)
    assert len(m.detect(img)) == 10
    f = m.last_frame
    assert f["overflow"] and f["detected"] > 10 and f["corners"] == 10
    assert f["finished_ns"] >= f["started_ns"] > 0


def test_the_grid_keeps_k_a_cell_and_adapts_from_frame_to_frame():
    img = harrier.read_image(photos()[2])
    h, w = img.shape
    m = harrier.Model(cells="4x3", per_cell=2, threshold=0)
    assert m.settings["cells"] == "4x3" and m.settings["per_cell"] == 2
    assert "cells='4x3', per_cell=2" in repr(m)
    cw, ch = -(-w // 4), -(-h // 3)
    for _ in range(3):
        c = m.detect(img)
        assert 0 < len(c) <= 24
        cell = (np.rint(c["x"]).astype(int) // cw) + 4 * (np.rint(c["y"]).astype(int) // ch)
        # a point half a pixel before a cell's edge belongs to the pixel on either side
        edge = (((c["x"] + 0.5) % cw) == 0) | (((c["y"] + 0.5) % ch) == 0)
        assert np.bincount(cell[~edge], minlength=12).max() <= 2
    # the one-shot function is a first frame: every cell at the threshold
    first = harrier.Model(cells="4x3", per_cell=2, threshold=0).detect(img)
    assert np.array_equal(harrier.detect(img, cells="4x3", per_cell=2, threshold=0), first)


def test_the_forstner_locator_puts_the_corner_where_the_edges_meet():
    # A bright square with its corners between pixels, at (39.5, 29.5) and (99.5, 79.5),
    # blurred by a 3x3 binomial: the fit's peak sits about 2 px inside each corner.
    img = np.full((110, 140), 40, np.uint8)
    img[30:80, 40:100] = 200
    b = img.astype(np.float64)
    for axis in (0, 1):
        b = (np.roll(b, 1, axis) + 2 * b + np.roll(b, -1, axis)) / 4
    img = np.rint(b).astype(np.uint8)
    truth = np.array([(39.5, 29.5), (99.5, 29.5), (39.5, 79.5), (99.5, 79.5)])

    def error(corners):
        pts = np.stack([corners["x"], corners["y"]], axis=1)
        return np.array([np.min(np.hypot(*(pts - t).T)) for t in truth])

    m = harrier.Model(locator="forstner")
    assert m.settings["locator"] == "forstner" and "locator='forstner'" in repr(m)
    fo, fit = error(m.detect(img)), error(harrier.detect(img))
    # Measured 0.022 px at each corner, the fit 1.79.
    assert fo.max() < 0.05, fo
    assert fit.min() > 1.0, fit


def test_settings_from_a_dict_and_keywords():
    m = harrier.Model({"threshold": 7, "k": 0.05}, threshold=9)
    assert m.settings["threshold"] == 9
    assert abs(m.settings["k"] - 0.05) < 1e-4
    assert m.settings["backend"] == "sim" and m.settings["locator"] == "fit"


@pytest.mark.parametrize(
    "settings, error, words",
    [
        (dict(treshold=5), TypeError, "unknown setting 'treshold'"),
        (dict(threshold=-1), ValueError, "invalid threshold -1"),
        (dict(threshold=2**32), ValueError, "invalid threshold"),
        (dict(threshold=1.5), ValueError, "invalid threshold 1.5"),
        (dict(k=0.25), ValueError, "invalid k 0.25"),
        (dict(k=float("nan")), ValueError, "invalid k"),
        (dict(k="0.04"), ValueError, "invalid k"),
        (dict(max_corners=-3), ValueError, "invalid max_corners"),
        (dict(backend="gpu"), ValueError, "invalid backend 'gpu'"),
        (dict(per_cell=4), ValueError, "needs cells"),
        (dict(cells="8x6", per_cell=9), ValueError, "per_cell 1..=8"),
        (dict(cells="8by6"), ValueError, "expected CxR"),
        (dict(cells=86), ValueError, "invalid cells 86"),
        (dict(cells="8x6", backend="cpu"), ValueError, "bit-exact model only"),
        (dict(locator="subpix"), ValueError, "invalid locator 'subpix'"),
        (dict(locator=1), ValueError, "invalid locator 1"),
        (dict(locator="forstner", backend="cpu"), ValueError, "bit-exact model only"),
    ],
)
def test_bad_settings_are_refused_clearly(settings, error, words):
    with pytest.raises(error, match=words):
        harrier.Model(**settings)


@pytest.mark.parametrize(
    "img, error, words",
    [
        (np.zeros((64, 64), np.float32), TypeError, "uint8.*float32"),
        (np.zeros((64, 64, 3), np.uint8), TypeError, r"2-D.*\(64, 64, 3\)"),
        ([[0] * 64] * 64, TypeError, "got a list"),
        (np.zeros((15, 64), np.uint8), ValueError, "64x15"),
        (np.zeros((16, 2049), np.uint8), ValueError, "2049x16"),
    ],
)
def test_bad_images_are_refused_clearly(img, error, words):
    with pytest.raises(error, match=words):
        harrier.detect(img)


def test_read_image_errors(tmp_path):
    with pytest.raises(ValueError, match="cannot read"):
        harrier.read_image(tmp_path / "missing.png")
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not an image")
    with pytest.raises(ValueError, match="not a readable image"):
        harrier.read_image(bad)
