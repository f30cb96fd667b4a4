"""harrier.Client against the real `harrier serve`."""

import collections
import os
import signal
import subprocess
import time

import numpy as np
import pytest

import harrier
from conftest import SEQ


TOKEN = "pytest-token-0123456789abcdef"
Service = collections.namedtuple("Service", "sock tcp")


def free_port():
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def service(harrier_bin, tmp_path):
    """The service on a Unix socket and on TCP (loopback, with a token)."""
    sock = tmp_path / "s.sock"
    cfg = tmp_path / "harrier.toml"
    (tmp_path / "token").write_text(TOKEN + "\n")
    tcp = f"127.0.0.1:{free_port()}"
    cfg.write_text(
        f'[service]\nsocket = "{sock}"\ntcp = "{tcp}"\ntcp_token_file = "{tmp_path / "token"}"\n'
        f'[pipeline]\ncores = 1\npolicy = "block"\n'
        f'[[camera]]\nsource = "{SEQ}"\nfps = 10\n'
    )
    log = open(tmp_path / "serve.log", "w")
    p = subprocess.Popen([str(harrier_bin), "serve", "--config", str(cfg)], stdin=subprocess.DEVNULL, stdout=log, stderr=log)
    try:
        for _ in range(400):
            if sock.exists():
                break
            time.sleep(0.025)
        assert sock.exists(), (tmp_path / "serve.log").read_text()
        yield Service(sock, tcp)
    finally:
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
        log.close()


def test_frames_from_the_service_are_the_models(service):
    files = sorted(SEQ.glob("*.png"))
    with harrier.Client(service.sock, name="pytest") as c:
        assert c.server.startswith("harrier")
        assert [cam["id"] for cam in c.cameras] == [0]
        c.subscribe()
        c.request_stats()
        frames, stats = [], []
        while len(frames) < 3:
            m = c.next(timeout=30)
            assert m is not None, "the service closed early"
            (frames if m["type"] == "frame" else stats).append(m)
        assert any(s["type"] == "stats" for s in stats)
    for f in frames:
        assert f["outcome"] == "corners"
        want = harrier.detect(harrier.read_image(files[f["seq"]]))
        assert len(want) > 0
        got = f["corners"]
        assert np.array_equal(got["x"], want["x"]) and np.array_equal(got["y"], want["y"])
        assert np.array_equal(got["score"], want["score"].astype(np.float32).astype(np.float64))
        assert f["core_us"] > 0
        # A folder without times.txt: each frame carries its file's modification time.
        assert f["clock"] == "file"
        assert f["capture_ns"] == os.stat(files[f["seq"]]).st_mtime_ns


def test_patches_over_tcp_are_the_pixels_around_each_corner(service):
    files = sorted(SEQ.glob("*.png"))
    with harrier.Client(tcp=service.tcp, token=TOKEN) as c:
        c.subscribe()
        c.request_patches(5)
        checked = 0
        frame = None
        while checked < 2:
            m = c.next(timeout=30)
            assert m is not None, "the service closed early"
            if m["type"] == "frame":
                frame = m
            elif m["type"] == "patches":
                assert frame is not None and (m["camera"], m["seq"]) == (frame["camera"], frame["seq"])
                img = harrier.read_image(files[frame["seq"]])
                h, w = img.shape
                p = m["patches"]
                assert p.dtype == np.uint8 and p.shape == (len(frame["corners"]), 5, 5)
                for i, (x, y) in enumerate(zip(frame["corners"]["x"], frame["corners"]["y"])):
                    cx, cy = int(np.floor(x + 0.5)), int(np.floor(y + 0.5))
                    rows = np.clip(np.arange(cy - 2, cy + 3), 0, h - 1)
                    cols = np.clip(np.arange(cx - 2, cx + 3), 0, w - 1)
                    assert np.array_equal(p[i], img[np.ix_(rows, cols)]), (frame["seq"], i)
                checked += 1


def test_the_frame_ring_gives_the_pixels_of_each_frame_and_not_over_tcp(service):
    files = sorted(SEQ.glob("*.png"))
    with harrier.Client(service.sock) as c:
        ring = c.open_ring(0)
        assert (ring.camera, ring.slots) == (0, 8)
        c.subscribe()
        read = 0
        while read < 3:
            m = c.next(timeout=30)
            assert m is not None, "the service closed early"
            if m["type"] != "frame":
                continue
            f = ring.read(m["seq"])
            # 8 slots at 10 frames/s: read at once, the frame is there.
            assert f is not None, m["seq"]
            img = harrier.read_image(files[m["seq"]])
            assert f["pixels"].dtype == np.uint8 and np.array_equal(f["pixels"], img)
            assert (f["seq"], f["capture_ns"], f["clock"]) == (m["seq"], m["capture_ns"], m["clock"])
            # The ring's pixels give the Frame's corners.
            want = harrier.detect(f["pixels"])
            assert np.array_equal(m["corners"]["x"], want["x"]) and np.array_equal(m["corners"]["y"], want["y"])
            read += 1
    with harrier.Client(tcp=service.tcp, token=TOKEN) as c:
        with pytest.raises(ConnectionError, match="Unix socket"):
            c.open_ring(0)


def test_a_timeout_loses_nothing_and_close_is_final(service):
    c = harrier.Client(service.sock)
    with pytest.raises(TimeoutError):
        c.next(timeout=0.01)  # nothing subscribed yet: nothing comes
    c.subscribe([0])
    m = c.next(timeout=30)
    assert m["type"] == "frame"
    c.close()
    c.close()
    with pytest.raises(ConnectionError, match="closed"):
        c.next(timeout=1)


def test_tcp_needs_the_token(service):
    with harrier.Client(tcp=service.tcp, token=TOKEN) as c:
        c.subscribe([0])
        assert c.next(timeout=30)["type"] == "frame"
    # without it (at the server's hello deadline, 5 s) or with a wrong one, the server
    # refuses (Error 10) and closes: no Welcome
    for token in (None, "wrong-token-0123456789abcdef"):
        with pytest.raises(ConnectionError, match="10"):
            harrier.Client(tcp=service.tcp, token=token, timeout=20)
    with pytest.raises(TypeError, match="token= is for tcp="):
        harrier.Client(service.sock, token=TOKEN)


def test_connection_errors_are_clear(tmp_path):
    with pytest.raises(ConnectionError, match="harrier service"):
        harrier.Client(tmp_path / "nobody.sock")
    with pytest.raises(ValueError, match="expected an address"):
        harrier.Client(tcp="localhost")
    with pytest.raises(TypeError, match="one of them"):
        harrier.Client()
    with pytest.raises(ValueError, match="positive"):
        harrier.Client(tmp_path / "s.sock", timeout=0)
