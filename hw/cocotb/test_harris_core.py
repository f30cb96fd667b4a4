"""harris_core through its real ports, driven by an AXI client we did not write.

cocotbext-axi's AxiLiteMaster configures the core; AxiStreamSource streams frames into
s_axis and AxiStreamSink takes the records from m_axis, both with seeded random pauses
(input gaps, output backpressure). Every output byte is compared with harrier-sim's
model::run_stream (through sim-backend/examples/expect.rs, path in $HARRIER_EXPECT), except
the end-of-frame record's `cycles` field (bytes 8..11 of the last record): it counts real
clock cycles from the first pixel to the last beat, so with random pauses it legitimately
differs from the model's ideal count (SPEC.md §6). Everything else, byte for byte.
"""

import os
import random
import re
import subprocess

import cocotb
from cocotb.clock import Clock
from cocotb.triggers import RisingEdge, Timer, with_timeout
from cocotbext.axi import (AxiLiteBus, AxiLiteMaster, AxiStreamBus, AxiStreamFrame,
                           AxiStreamSink, AxiStreamSource)


def register_map(path):
    """The localparams of harris_regs.vh (generated from harrier-sim's regs.rs): name -> value."""
    with open(path) as f:
        text = f.read()
    hexes = re.findall(r"localparam \[\d+:0\] (\w+) = \d+'h([0-9a-fA-F]+);", text)
    regs = {n: int(v, 16) for n, v in hexes}
    regs.update((n, int(v)) for n, v in re.findall(r"localparam integer (\w+) = (\d+);", text))
    if "REG_CONTROL" not in regs:
        raise RuntimeError(f"{path}: no register map found")
    return regs


REGS = register_map(os.path.join(os.environ["RTL"], "harris_regs.vh"))
REG_CONTROL, REG_STATUS, REG_WIDTH, REG_HEIGHT = (
    REGS[n] for n in ("REG_CONTROL", "REG_STATUS", "REG_WIDTH", "REG_HEIGHT"))
REG_THRESHOLD, REG_K, REG_MAX_CORNERS, REG_FRAMES = (
    REGS[n] for n in ("REG_THRESHOLD", "REG_K", "REG_MAX_CORNERS", "REG_FRAMES"))
CONTROL_ENABLE = 1 << REGS["CONTROL_ENABLE_LSB"]
DEFAULT = dict(threshold=REGS["REG_THRESHOLD_RESET"], k=REGS["REG_K_RESET"],
               max_corners=REGS["REG_MAX_CORNERS_RESET"])  # the reset values (SPEC.md §8)
EXPECT = os.environ["HARRIER_EXPECT"]
IMAGES = os.environ["HARRIER_IMAGES"]
WORK = os.environ["HARRIER_COCOTB_WORK"]


def expected(stream, w, h, threshold, k, max_corners, frame):
    """The model's bytes for this stream (harrier-sim, model::run_stream)."""
    args = [EXPECT, "run"] + [str(v) for v in (w, h, threshold, k, max_corners, frame)]
    return subprocess.run(args, input=bytes(stream), capture_output=True, check=True).stdout


def gray(name, crop=None):
    """A photo from data/images as 8-bit luma, cropped to (x, y, w, h)."""
    out = os.path.join(WORK, "pixels.bin")
    args = [EXPECT, "gray", os.path.join(IMAGES, name), out] + [str(v) for v in (crop or ())]
    w, h = map(int, subprocess.run(args, capture_output=True, check=True, text=True).stdout.split())
    with open(out, "rb") as f:
        return f.read(), w, h


def without_cycles(records):
    """The stream's bytes with the end-of-frame record's cycles field blanked."""
    b = bytearray(records)
    if len(b) >= 16:
        b[-8:-4] = bytes(4)
    return bytes(b)


def pauses(rng, pct):
    while True:
        yield rng.randrange(100) < pct


class Bench:
    def __init__(self, dut, seed):
        self.dut = dut
        self.rng = random.Random(seed)
        self.axil = AxiLiteMaster(AxiLiteBus.from_prefix(dut, "s_axil"), dut.clk, dut.rst)
        self.src = AxiStreamSource(AxiStreamBus.from_prefix(dut, "s_axis"), dut.clk, dut.rst)
        self.sink = AxiStreamSink(AxiStreamBus.from_prefix(dut, "m_axis"), dut.clk, dut.rst)
        self.frame = 0  # the FRAMES counter the next frame will carry
        self.cfg = dict(DEFAULT)

    async def reset(self):
        cocotb.start_soon(Clock(self.dut.clk, 10, unit="ns").start())
        self.dut.rst.value = 1
        for _ in range(4):
            await RisingEdge(self.dut.clk)
        self.dut.rst.value = 0
        await RisingEdge(self.dut.clk)
        await self.write(REG_CONTROL, CONTROL_ENABLE)

    async def write(self, addr, value):
        await self.axil.write_dword(addr, value)

    async def read(self, addr):
        return await self.axil.read_dword(addr)

    def stalls(self, in_pct, out_pct):
        self.src.set_pause_generator(pauses(self.rng, in_pct) if in_pct else None)
        self.sink.set_pause_generator(pauses(self.rng, out_pct) if out_pct else None)
        # cancelling a generator leaves its last pause in force
        self.src.pause = bool(in_pct) and self.src.pause
        self.sink.pause = bool(out_pct) and self.sink.pause

    async def frame_check(self, what, stream, w, h, **cfg):
        """Configure, stream one transfer, compare the records with the model's."""
        want_cfg = dict(DEFAULT, **cfg)
        regs = (REG_WIDTH, w), (REG_HEIGHT, h), (REG_THRESHOLD, want_cfg["threshold"]), \
            (REG_K, want_cfg["k"]), (REG_MAX_CORNERS, want_cfg["max_corners"])
        for addr, v in regs:
            await self.write(addr, v)
        want = expected(stream, w, h, want_cfg["threshold"], want_cfg["k"],
                        want_cfg["max_corners"], self.frame)
        await self.src.send(AxiStreamFrame(bytes(stream)))
        # generous bound: 40 cycles per beat in and out (95% pauses give 20)
        bound = 40 * (max(len(stream), w * h) + 2 * w + 200 + 2 * len(want))
        rx = await with_timeout(self.sink.recv(), bound * 10, "ns")
        got = bytes(rx.tdata)
        assert rx.tkeep is None or all(rx.tkeep), f"{what}: TKEEP not all ones"
        assert len(got) % 16 == 0, f"{what}: {len(got)} bytes, not whole records"
        assert without_cycles(got) == without_cycles(want), (
            f"{what} ({w}x{h}, {len(stream)} beats, {cfg}): {len(got) // 16} records, "
            f"model {len(want) // 16}; first difference at byte "
            f"{next((i for i, (a, b) in enumerate(zip(got, want)) if a != b), min(len(got), len(want)))}")
        self.frame += 1
        assert await self.read(REG_FRAMES) == self.frame, f"{what}: FRAMES"
        self.dut._log.info("%-28s %4dx%-4d %7d beats: %3d records, bit-exact", what, w, h,
                           len(stream), len(got) // 16)


def adversarial(rng):
    """(name, stream, w, h, cfg): frames built to break things."""
    w, h = 48, 40
    n = w * h

    def img(f):
        return bytes(f(x, y) & 0xFF for y in range(h) for x in range(w))

    yield "constant 0", img(lambda x, y: 0), w, h, {}
    yield "constant 255", img(lambda x, y: 255), w, h, {}
    for s in (1, 3, 8):
        yield f"checkerboard {s}px", img(lambda x, y, s=s: 255 * (((x // s) + (y // s)) % 2)), w, h, {}
    yield "checkerboard 4px thr 0", img(lambda x, y: 255 * (((x // 4) + (y // 4)) % 2)), w, h, dict(threshold=0)
    yield "impulse bright", img(lambda x, y: 255 if (x, y) == (w // 2, h // 2) else 0), w, h, {}
    yield "impulse dark", img(lambda x, y: 0 if (x, y) == (w // 2, h // 2) else 255), w, h, {}
    yield "impulse corner region", img(lambda x, y: 255 if (x, y) == (6, 6) else 0), w, h, dict(threshold=0)
    yield "edge vertical", img(lambda x, y: 255 * (x >= w // 2)), w, h, {}
    yield "edge diagonal", img(lambda x, y: 255 * (x > y)), w, h, {}
    yield "quadrants", img(lambda x, y: 255 * ((x >= w // 2) != (y >= h // 2))), w, h, {}
    noise = bytes(rng.randrange(256) for _ in range(n))
    yield "noise", noise, w, h, {}
    yield "noise k 0", noise, w, h, dict(k=0)
    yield "noise k 16383", noise, w, h, dict(k=16383)
    yield "noise max corners 3", noise, w, h, dict(max_corners=3, threshold=0)
    yield "noise max corners 0", noise, w, h, dict(max_corners=0)
    yield "short frame (half)", noise[: n // 2], w, h, {}
    yield "short frame (1 beat)", noise[:1], w, h, {}
    yield "long frame (+17)", noise + bytes(17), w, h, {}
    yield "smallest frame 16x16", bytes(rng.randrange(256) for _ in range(256)), 16, 16, dict(threshold=0)
    yield "bad config width 15", noise[:15 * 16], 15, 16, {}
    yield "bad config k 16384", noise[:40], w, h, dict(k=16384)
    yield "after bad config", noise, w, h, {}


STALLS = [(0, 0), (30, 30), (75, 0), (0, 75)]


@cocotb.test()
async def adversarial_frames(dut):
    """Adversarial frames, each without stalls and under one of three stall patterns."""
    bench = Bench(dut, seed=1)
    await bench.reset()
    rng = random.Random(2)
    for n, (name, stream, w, h, cfg) in enumerate(adversarial(rng)):
        for i, o in (STALLS[0], STALLS[1 + n % 3]):
            bench.stalls(i, o)
            await bench.frame_check(f"{name} [{i}/{o}]", stream, w, h, **cfg)


@cocotb.test()
async def backpressure(dut):
    """Dense corners (an impulse every 4 px, threshold 0) under 95% output backpressure:
    more records than the record FIFO holds wait at once, so ce must stall the pipeline."""
    bench = Bench(dut, seed=5)
    await bench.reset()
    w, h = 64, 48
    grid = bytes(255 if x % 4 == 2 and y % 4 == 2 else 0 for y in range(h) for x in range(w))
    for i, o in ((0, 0), (0, 95), (50, 95)):
        bench.stalls(i, o)
        await bench.frame_check(f"impulse grid 4px [{i}/{o}]", grid, w, h, threshold=0)


@cocotb.test()
async def photo_crops(dut):
    """96x64 crops of photos from data/images, 30% input gaps and 30% backpressure."""
    bench = Bench(dut, seed=3)
    await bench.reset()
    bench.stalls(30, 30)
    names = sorted(os.listdir(IMAGES))
    for name in names[:: max(1, len(names) // int(os.environ.get("HARRIER_CROPS", "8")))]:
        pix, w, h = gray(name, (40, 40, 96, 64))
        await bench.frame_check(f"{name} crop", pix, w, h)


@cocotb.test()
async def full_photo(dut):
    """One whole photo, 20% input gaps and 20% backpressure."""
    bench = Bench(dut, seed=4)
    await bench.reset()
    bench.stalls(20, 20)
    pix, w, h = gray(os.environ.get("HARRIER_FULL_PHOTO", "skimage_text.png"))
    await bench.frame_check("full photo", pix, w, h)
