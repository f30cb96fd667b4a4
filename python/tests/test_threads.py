"""The GIL is released while the model runs: frames on a thread pool overlap in time."""

import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

import harrier
from conftest import photos


def test_frames_on_a_thread_pool_overlap_and_give_the_serial_results():
    imgs = [harrier.read_image(p) for p in photos()[:8]] * 2
    serial = [harrier.detect(i) for i in imgs]
    local = threading.local()

    def work(img):
        # One Model per thread (a Model runs one frame at a time).
        if not hasattr(local, "model"):
            local.model = harrier.Model()
        c = local.model.detect(img)
        f = local.model.last_frame
        return c, (f["started_ns"], f["finished_ns"])

    with ThreadPoolExecutor(max_workers=4) as pool:
        results = list(pool.map(work, imgs))
    for (c, _), want in zip(results, serial):
        assert np.array_equal(c, want)
    # The model's own start and end of each frame: with the GIL held no two could overlap
    # (a count, not a timing threshold). Overlap shows the pool runs frames concurrently;
    # on idle cores that is the speed-up.
    spans = sorted(span for _, span in results)
    overlaps = sum(
        1 for i, (s, e) in enumerate(spans) for (s2, _) in spans[i + 1 :] if s2 < e
    )
    assert overlaps > 0, spans
