"""harrier: Harris corners, bit-exact with the harrier FPGA pipeline, for numpy.

    import harrier
    img = harrier.read_image("data/images/wide_sail_1241x376.png")  # or any HxW uint8 array
    corners = harrier.detect(img, threshold=5000)   # structured array: x, y, score
    corners["x"], corners["y"], corners["score"]

    model = harrier.Model(threshold=5000)           # many frames, buffers kept
    for frame in frames:
        corners = model.detect(frame)
        model.last_frame["overflow"]                # the end-of-frame record

    harrier.read_corners("corners.bin")             # `harrier run --format bin` files
    with harrier.Client("/run/harrier/harrier.sock") as c:   # the feature service
        c.subscribe()
        for msg in c: ...

The settings are `harrier detect`'s flags: threshold, k, max_corners, cells and per_cell (the
per-cell grid), locator ('fit', or 'forstner': where the edges meet), backend ('sim' the
bit-exact model, or 'cpu' the float reference). Coordinates follow OpenCV: x to the right, y
down, pixel (i, j)'s centre at (i, j). The GIL is released while the model runs, so a thread
pool runs frames in parallel (one Model per thread). See python/README.md.
"""

from ._harrier import (
    CORNER_DTYPE,
    DEFAULT_MAX_CORNERS,
    DEFAULT_THRESHOLD,
    Client,
    Model,
    Ring,
    read_corners,
    read_image,
)

__all__ = [
    "CORNER_DTYPE",
    "DEFAULT_MAX_CORNERS",
    "DEFAULT_THRESHOLD",
    "Client",
    "Model",
    "Ring",
    "detect",
    "read_corners",
    "read_image",
]


def detect(img, **settings):
    """The corners of one frame: `img` a 2-D uint8 array (H x W grey levels).

    Returns a structured array of CORNER_DTYPE (x, y, score) in raster order of the corners'
    integer pixels: what `harrier detect IMAGE` prints, bit for bit. For many frames, or to
    read the end-of-frame record (overflow, detected), use a Model.
    """
    return Model(**settings).detect(img)
