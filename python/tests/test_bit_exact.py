"""harrier.detect against `harrier detect`'s JSON (the real binary), no tolerance."""

import json

import numpy as np
import pytest

import harrier
from conftest import photos

PHOTOS = photos()


def test_the_photo_set_is_here():
    assert len(PHOTOS) == 23, [p.name for p in PHOTOS]


def cli(run_harrier, path, *flags):
    return json.loads(run_harrier("detect", path, "--format", "json", *flags).stdout)


def assert_same(corners, want):
    assert corners.dtype == harrier.CORNER_DTYPE
    assert len(corners) == len(want["corners"])
    for field in ("x", "y", "score"):
        expected = np.array([c[field] for c in want["corners"]], dtype=np.float64)
        assert np.array_equal(corners[field], expected), field


def frame_record(model):
    rec = dict(model.last_frame)
    for k in ("started_ns", "finished_ns", "width", "height", "backend"):
        rec.pop(k)
    return rec


@pytest.mark.parametrize("path", PHOTOS, ids=lambda p: p.name)
def test_detect_is_the_binary_bit_for_bit(run_harrier, path):
    want = cli(run_harrier, path)
    model = harrier.Model()
    corners = model.detect(harrier.read_image(path))
    assert_same(corners, want)
    assert frame_record(model) == want["frame"]
    assert (model.last_frame["width"], model.last_frame["height"]) == (want["width"], want["height"])
    assert len(corners) > 0


# Other settings (a low threshold, k at both ends, a cap that overflows, the Förstner locator)
# on a fixed subset of
# 6 photos, and the float reference on 3.
SETTINGS = [
    dict(threshold=1000, k=0.02),
    dict(threshold=20000, k=0.2),
    dict(threshold=0, max_corners=50),
    dict(locator="forstner"),
]


@pytest.mark.parametrize("path", PHOTOS[::4], ids=lambda p: p.name)
@pytest.mark.parametrize("settings", SETTINGS, ids=str)
def test_settings_are_the_binarys_flags(run_harrier, path, settings):
    flags = [f"--{k.replace('_', '-')}={v}" for k, v in settings.items()]
    want = cli(run_harrier, path, *flags)
    model = harrier.Model(settings)
    assert_same(model.detect(harrier.read_image(path)), want)
    assert frame_record(model) == want["frame"]


@pytest.mark.parametrize("path", PHOTOS[:3], ids=lambda p: p.name)
def test_the_cpu_backend_is_the_binarys(run_harrier, path):
    want = cli(run_harrier, path, "--backend", "cpu")
    assert_same(harrier.detect(harrier.read_image(path), backend="cpu"), want)


def test_read_image_is_an_independent_decoders_grey(run_harrier):
    # For the grey photos, OpenCV's PNG decoder gives the same pixels: the comparison above
    # does not rest on harrier's decoder alone.
    cv2 = pytest.importorskip("cv2")
    grey = 0
    for path in PHOTOS:
        raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if raw.ndim == 2 and raw.dtype == np.uint8:
            assert np.array_equal(harrier.read_image(path), raw), path.name
            grey += 1
    assert grey >= 5
