#!/usr/bin/env python3
"""hw/mutate: the mutation sweep's stimulus, and its check against harrier-sim.

  gen.py script --rtl hw/rtl --expect EXPECT --images data/images --out DIR [--grid]
      writes DIR/script.txt (harness.cpp's commands) and DIR/frames/*.bin, and DIR/checks.json
      (the frames whose records harrier-sim predicts: legal in both the model and this build);
      --grid (run.sh --grid: the GRID = 1 build at 64x48) adds the grid's frames (grid_frames)
  gen.py check --expect EXPECT --out DIR --log golden.log
      the unmutated core's log: every checked frame's records equal model::run_stream's bytes
      (the end-of-frame record's cycles field too when the frame ran without stalls and
      was not longer than W·H)
  gen.py candidates --family hunt|hunt2|hunt3 --first I --count N --rtl hw/rtl --out DIR
      DIR/script.txt of search candidates I..I+N-1 (see hunt), for a survivor hunt: run the
      harness on it with mutsel 0 for DIR/golden.log, then each survivor against it

The core is built as the formal jobs build it (MAX_WIDTH 32, MAX_HEIGHT 16, MIN_SIZE 2,
FIFO_DEPTH 4): frames are at most 32x16; frames the model calls BAD but this build takes
(W or H < 16, W > 32 or H > 16 the other way round) are compared with the unmutated core only.
"""
import argparse
import json
import os
import random
import re
import subprocess
import sys

MAX_W, MAX_H, MIN_SIZE = 32, 16, 2
# run.sh --grid builds the core at 64x48, for the grid's frames
GRID_MAX_W, GRID_MAX_H = 64, 48


def register_map(path):
    text = open(path).read()
    regs = {n: int(v, 16) for n, v in re.findall(r"localparam \[\d+:0\] (\w+) = \d+'h([0-9a-fA-F]+);", text)}
    regs.update((n, int(v)) for n, v in re.findall(r"localparam integer (\w+) = (\d+);", text))
    if "REG_CONTROL" not in regs:
        sys.exit(f"gen.py: {path}: no register map")
    return regs


def expect_run(exe, stream, w, h, thr, k, mc, frame):
    args = [exe, "run"] + [str(v) for v in (w, h, thr, k, mc, frame)]
    return subprocess.run(args, input=bytes(stream), capture_output=True, check=True).stdout


def gray(exe, images, work, name, x, y, w, h):
    out = os.path.join(work, "gray.bin")
    subprocess.run([exe, "gray", os.path.join(images, name), out, str(x), str(y), str(w), str(h)],
                   capture_output=True, check=True)
    data = open(out, "rb").read()
    os.remove(out)
    return data


def model_legal(w, h, k):
    return 16 <= w <= 2048 and 16 <= h <= 2048 and k < 16384


def build_legal(w, h, k):
    return MIN_SIZE <= w <= MAX_W and MIN_SIZE <= h <= MAX_H and k < 16384


# Three families of candidate frames (deterministic in i) that a search for the sweep's survivors
# drew from (issue 18): `gen.py candidates --family hunt --first 0 --count 1800 --rtl hw/rtl --out
# DIR` writes a script of them (the stall seed of candidate i is i), each survivor ran on it
# (`harness DIR/script.txt ID DIR/golden.log`), and script() keeps the candidates that killed one
# (the search's finds, at its end)
def hunt(i):
    """Search family 1, candidate i (extreme contrast: binary noise, checkers, impulses, blocks,
    stripes, quadrants; k, THRESHOLD, MAX_CORNERS, stalls): (name, w, h, pix, thr, k, mc, stall)"""
    r = random.Random(90000 + i)
    fam = i % 9
    w = r.choice((32, 32, 32, 32, 31, 28, 24, 17, 16))
    h = 16
    kk = r.choice((0, 0, 1, 2621, 16383, 16383, r.randrange(16384)))
    thr, mc, st = 0, 8192, (0, 0)
    lv = lambda: r.choice((0, 0, 255, 255, r.randrange(256)))
    if fam == 0:
        p = r.choice((0.1, 0.25, 0.5, 0.75, 0.9))
        pix = [255 * (r.random() < p) for _ in range(w * h)]
        name = f"binary noise p {p}"
    elif fam == 1:
        cx, cy, ox, oy = r.randrange(1, 6), r.randrange(1, 6), r.randrange(6), r.randrange(6)
        a, b = r.choice(((0, 255), (255, 0), (0, 128), (r.randrange(256), r.randrange(256))))
        pix = [(a, b)[((x + ox) // cx + (y + oy) // cy) & 1] for y in range(h) for x in range(w)]
        name = f"checker {cx}x{cy}"
    elif fam == 2:
        bg = r.choice((0, 255, 128, r.randrange(256)))
        fg = r.choice((0, 255)) if bg == 128 else 255 - bg if r.random() < 0.8 else r.randrange(256)
        pts = {(r.randrange(w), r.randrange(h)) for _ in range(r.randrange(1, 6))}
        pix = [fg if (x, y) in pts else bg for y in range(h) for x in range(w)]
        name = f"impulses {len(pts)}"
    elif fam == 3:
        pix = [lv() for _ in range(w * h)]
        for _ in range(r.randrange(1, 5)):
            x0, y0, x1, y1 = r.randrange(w), r.randrange(h), r.randrange(w), r.randrange(h)
            c = lv()
            for y in range(min(y0, y1), max(y0, y1) + 1):
                for x in range(min(x0, x1), max(x0, x1) + 1):
                    pix[y * w + x] = c
        name = "blocks"
    elif fam == 4:
        pix = [r.randrange(256) for _ in range(w * h)]
        thr = (1 << r.randrange(32)) + r.randrange(1 << 10)
        name = "noise thr"
    elif fam == 5:
        pix = [255 * r.randrange(2) for _ in range(w * h)]
        thr = r.choice((0, 1 << r.randrange(20, 31), r.randrange(1 << 31)))
        mc = r.choice((1, 2, 3, 4, 8192))
        name = "binary thr mc"
    elif fam == 6:
        vert = r.random() < 0.5
        cuts = sorted(r.sample(range(1, 16), r.randrange(1, 6)))
        cl = [lv() for _ in range(len(cuts) + 1)]
        band = lambda t: cl[sum(t >= c for c in cuts)]
        pix = [band(x if vert else y) for y in range(h) for x in range(w)]
        name = "stripes"
    elif fam == 7:
        pix = [0] * (w * h)
        a, b, c, d = lv(), lv(), lv(), lv()
        px, py = r.randrange(4, w - 4), r.randrange(4, h - 4)
        pix = [(a, b, c, d)[(x >= px) + 2 * (y >= py)] for y in range(h) for x in range(w)]
        name = "quadrant"
    else:
        pix = [255 * r.randrange(2) for _ in range(w * h)]
        st = r.choice(((0, 90), (0, 97), (50, 50), (10, 95), (90, 0)))
        name = "binary stalls"
    return name, w, h, pix, thr, kk, mc, st


def hunt2(i):
    """Search family 2, candidate i: corners of random contrast for the fit (quadrants, checkers,
    rectangles, dots of random levels)"""
    r = random.Random(70000 + i)
    fam = i % 4
    w, h = 32, 16
    kk = r.choice((0, 0, 1, 100, 2621, r.randrange(16384)))
    if fam == 0:
        a, b, c, d = (r.randrange(256) for _ in range(4))
        px, py = r.randrange(6, 26), r.randrange(5, 11)
        pix = [(a, b, c, d)[(x >= px) + 2 * (y >= py)] for y in range(h) for x in range(w)]
        name = "quadrant levels"
    elif fam == 1:
        cx, cy, ox, oy = r.randrange(3, 11), r.randrange(3, 11), r.randrange(11), r.randrange(11)
        a = r.randrange(256); b = r.randrange(256)
        pix = [(a, b)[((x + ox) // cx + (y + oy) // cy) & 1] for y in range(h) for x in range(w)]
        name = "checker levels"
    elif fam == 2:
        pix = [r.randrange(256)] * (w * h)
        for _ in range(r.randrange(1, 4)):
            x0, y0 = r.randrange(w), r.randrange(h)
            x1, y1 = x0 + r.randrange(2, 12), y0 + r.randrange(2, 8)
            c = r.randrange(256)
            for y in range(y0, min(h, y1)):
                for x in range(x0, min(w, x1)):
                    pix[y * w + x] = c
        name = "rectangles levels"
    else:
        pts = [(r.randrange(4, 28), r.randrange(3, 13), r.randrange(-255, 256)) for _ in range(r.randrange(1, 5))]
        bg = r.randrange(256)
        pix = [max(0, min(255, bg + sum(v * (abs(x - px) <= 1 and abs(y - py) <= 1) for px, py, v in pts)))
               for y in range(h) for x in range(w)]
        name = "dots levels"
    return name, w, h, pix, 0, kk, 8192, (0, 0)


def hunt3(i):
    """Search family 3, candidate i: images symmetric about a half-pixel axis or point with their detail
    near it, so that equal scores pair up at local maxima (the NMS's raster tie rule)"""
    r = random.Random(50000 + i)
    w, h = 32, 16
    kind = ("x", "y", "point")[i % 3]
    ax, ay = r.randrange(12, 21), r.randrange(7, 10)
    bg = r.randrange(256)
    base = [bg] * (w * h)
    for y in range(h):
        for x in range(w):
            if abs(x - ax) <= 4 and abs(y - ay) <= 4 and r.random() < 0.6:
                base[y * w + x] = r.choice((0, 255, r.randrange(256)))
    def px(x, y):
        mx = 2 * ax - 1 - x if kind != "y" else x
        my = 2 * ay - 1 - y if kind != "x" else y
        if 0 <= mx < w and 0 <= my < h and (my, mx) < (y, x):
            return base[my * w + mx]
        return base[y * w + x]
    pix = [px(x, y) for y in range(h) for x in range(w)]
    return f"ties {kind}", w, h, pix, 0, r.choice((0, 1, 2621, 16383)), 8192, (0, 0)


def script(a):
    R = register_map(os.path.join(a.rtl, "harris_regs.vh"))
    reg = {n[4:]: v for n, v in R.items() if n.startswith("REG_") and not n.endswith("_RESET")}
    EN, IRQ_EN = 1 << R["CONTROL_ENABLE_LSB"], 1 << R["CONTROL_IRQ_EN_LSB"]
    SOFT, CLEAR = 1 << R["CONTROL_SOFT_RESET_LSB"], 1 << R["CONTROL_CLEAR_COUNTERS_LSB"]
    DONE = 1 << R["STATUS_DONE_LSB"]
    os.makedirs(os.path.join(a.out, "frames"), exist_ok=True)
    lines, checks = [], []
    rng = random.Random(18)
    nframe = [0]

    def L(s):
        lines.append(s)

    def rd(n):
        L(f"r {reg[n]:x}")

    def wr(n, v, strb=0xF):
        L(f"w {reg[n]:x} {v & 0xffffffff:x} {strb:x}")

    def cfg(w, h, thr=R["REG_THRESHOLD_RESET"], k=R["REG_K_RESET"], mc=R["REG_MAX_CORNERS_RESET"], ctrl=EN | IRQ_EN):
        wr("WIDTH", w); wr("HEIGHT", h); wr("THRESHOLD", thr); wr("K", k); wr("MAX_CORNERS", mc)
        if a.grid:  # the register tests write every address: GRID too in the GRID = 1 build
            wr("GRID", 0)
        wr("CONTROL", ctrl)
        return dict(w=w, h=h, thr=thr, k=k, mc=mc)

    def after():
        for n in ("STATUS", "FRAMES", "CORNERS", "DETECTED", "CYCLES", "SIZE_ERRORS"):
            rd(n)
        L("irq")
        wr("STATUS", DONE)
        rd("STATUS")
        L("irq")

    def frame(pix, c, stall=(0, 0), at=None, check=True, name=None, seed=None, then=None, before=None, read=None,
              write=None, setreg=None):
        nframe[0] += 1
        fname = f"f{nframe[0]:03d}.bin"
        open(os.path.join(a.out, "frames", fname), "wb").write(bytes(pix))
        if then is not None:  # a second transfer right behind (one frame command, two frames)
            fname2 = f"f{nframe[0]:03d}b.bin"
            open(os.path.join(a.out, "frames", fname2), "wb").write(bytes(then))
        L(f"stall {stall[0]} {stall[1]} {nframe[0] if seed is None else seed}")
        L(f"taps {c['w'] & 0xFFFF} {c['h'] & 0xFFFF}")
        rd("FRAMES")
        idx = len([x for x in lines if x.startswith("frame ")])
        L(f"frame frames/{fname}" + (f" at {at[0]} {reg['CONTROL']:x} {at[1]:x}" if at else "")
          + (f" read {read[0]} {reg[read[1]]:x}" if read else "")
          + (f" at {write[0]} {reg[write[1]]:x} {write[2]:x}" if write else "")
          + (f" set {setreg[0]} {reg[setreg[1]]:x} {setreg[2]:x}" if setreg else "")
          + (f" then frames/{fname2}" if then is not None else ""))
        ok = check and at is None and write is None and setreg is None and model_legal(c["w"], c["h"], c["k"]) and \
            build_legal(c["w"], c["h"], c["k"]) == model_legal(c["w"], c["h"], c["k"])
        if ok:
            checks.append(dict(frame=idx, file=fname, stalls=list(stall), name=name,
                               then=fname2 if then is not None else None, **c))
        if before is not None:  # register traffic while DONE is set, before after() clears it
            before()
        after()

    def noise(w, h, seed):
        r = random.Random(seed)
        return [r.randrange(256) for _ in range(w * h)]

    def pattern(w, h, f):
        return [f(x, y) & 255 for y in range(h) for x in range(w)]

    # registers: reset values, every RW field back, strobes, read-only writes, unmapped
    L("reset 4")
    for n in sorted(reg, key=lambda n: reg[n]):
        rd(n)
    L("r 40"); L("r ffc"); L("irq")
    for n in ("WIDTH", "HEIGHT", "THRESHOLD", "K", "MAX_CORNERS", "CONTROL"):
        for v, s in ((0xFFFFFFFF, 0xF), (0x5A5AA5A5, 0xF), (0x12345678, 0x5), (0x87654321, 0xA), (0, 0x3)):
            wr(n, v, s); rd(n)
    wr("CONTROL", 0)
    for n in ("ID", "VERSION", "CAPS", "MAX_SIZE", "FRAMES", "CORNERS", "DETECTED", "CYCLES", "SIZE_ERRORS"):
        wr(n, 0xFFFFFFFF); rd(n)
    L("w 40 ffffffff f"); L("r 40")
    # every register's address with one bit flipped (an alias in the decode reads it, or a
    # write lands on it): unmapped ones read 0, mapped ones their register
    wr("WIDTH", 0x1234); wr("HEIGHT", 0x4321); wr("THRESHOLD", 0xA5A5A5A5); wr("K", 0x1A5)
    wr("MAX_CORNERS", 0x5A5A5A5A); wr("CONTROL", IRQ_EN)
    # (one and two bits: a decode mutant may flip one address bit under another)
    addrs = sorted({(v ^ (1 << b) ^ (1 << c)) & 0xFFC for v in reg.values() for b in range(2, 12)
                    for c in range(2, 12)} - set(reg.values()))
    for ad in addrs:
        L(f"r {ad:x}")
    for ad in addrs[::5]:
        L(f"r {ad | 3:x}")
    for ad in addrs:
        L(f"w {ad:x} ffffffff f")
    for n in sorted(reg, key=lambda n: reg[n]):
        rd(n)
    wr("CONTROL", 0)

    images = [("skimage_checkerboard.png", 40, 40), ("skimage_camera.png", 200, 100),
              ("sporco_barbara.png", 300, 250), ("skimage_text.png", 100, 60),
              ("skimage_brick.png", 120, 200), ("skimage_astronaut.png", 200, 150),
              ("skimage_coins.png", 150, 120), ("sklearn_flower.png", 300, 200)]
    for i, (img, x, y) in enumerate(images):
        pix = gray(a.expect, a.images, a.out, img, x, y, 32, 16)
        frame(pix, cfg(32, 16, thr=0 if i % 2 else 5000 * (i + 1)), name=f"{img} 32x16")
    for img, x, y, w in (("skimage_camera.png", 60, 60, 24), ("sporco_barbara.png", 10, 10, 17)):
        frame(gray(a.expect, a.images, a.out, img, x, y, w, 16), cfg(w, 16, thr=0), name=f"{img} {w}x16")
    # many corners, for the fit and its divider: two 32x16 crops of every photo, low thresholds,
    # k over its range, one of the two under stalls
    crng = random.Random(7)
    for img in sorted(f for f in os.listdir(a.images) if f.endswith(".png")):
        out = os.path.join(a.out, "gray.bin")
        iw, ih = map(int, subprocess.run([a.expect, "gray", os.path.join(a.images, img), out],
                                         capture_output=True, check=True, text=True).stdout.split())
        os.remove(out)
        for j in range(2):
            x, y = crng.randrange(iw - 32), crng.randrange(ih - 16)
            c = cfg(32, 16, thr=crng.choice((0, 0, 100, 2000)), k=crng.choice((0, 1, 2621, 2621, 8000, 16383)))
            frame(gray(a.expect, a.images, a.out, img, x, y, 32, 16), c, stall=(30, 30) if j else (0, 0),
                  name=f"{img} at {x},{y}")
    # more corners: noise and photo crops at threshold 0, every k and width; corners in the first
    # rows fill the 4-record FIFO under backpressure while the rows that decide later corners are
    # still coming in (the skid buffer's second register, the stall paths)
    for j in range(200):
        w = crng.choice((32, 32, 32, 30, 27, 20, 16))
        c = cfg(w, 16, thr=crng.choice((0, 0, 1, 50)), k=crng.randrange(16384),
                mc=crng.choice((8192, 8192, 8192, 2, 5)))
        st = crng.choice(((0, 0), (0, 0), (0, 95), (0, 80), (5, 90), (40, 40), (80, 10)))
        if j % 2:
            img = crng.choice(sorted(f for f in os.listdir(a.images) if f.endswith(".png")))
            pix = gray(a.expect, a.images, a.out, img, crng.randrange(100), crng.randrange(100), w, 16)
        else:
            pix = noise(w, 16, 2000 + j)
        frame(pix, c, stall=st, name=f"more corners {j}")
    for st in ((0, 95), (0, 99), (3, 97)):
        frame(pattern(32, 16, adv_checker := (lambda x, y: 255 * ((x // 2 + y // 2) & 1))), cfg(32, 16, thr=0), stall=st,
              name=f"checker2 backpressure {st}")
    for j in range(6):
        # impulses on ramps and saddles: flat or one-sided windows for the fit's divider
        px, py = 8 + j * 3, 6 + (j % 4)
        f = [lambda x, y: x * 6 + 255 * ((x, y) == (px, py)) // 2,
             lambda x, y: 128 + (x - px) * (y - py) * 4,
             lambda x, y: 255 * ((x - px) ** 2 + (y - py) ** 2 < 5),
             lambda x, y: min(255, 40 * abs(x - px) + 3 * abs(y - py)),
             lambda x, y: 255 * (x > px and y > py),
             lambda x, y: 255 * (x + 2 * y > px + 2 * py)][j]
        for k in (0, 2621, 16383):
            frame(pattern(32, 16, lambda x, y: max(0, min(255, f(x, y)))), cfg(32, 16, thr=0, k=k), name=f"shape {j} k {k}")
    for s_ in range(4):
        r = random.Random(1000 + s_)
        frame([255 * r.randrange(2) for _ in range(512)], cfg(32, 16, thr=0, k=(0, 1000, 2621, 16383)[s_]),
              name=f"binary noise {s_}")
    adv = {
        "checker1": lambda x, y: 255 * ((x + y) & 1),
        "checker3": lambda x, y: 255 * ((x // 3 + y // 3) & 1),
        "checker4": lambda x, y: 255 * ((x // 4 + y // 4) & 1),
        "quadrants": lambda x, y: 255 * ((x >= 16) ^ (y >= 8)),
        "impulse": lambda x, y: 255 * ((x, y) in ((16, 8), (7, 7), (24, 9))),
        "dark_impulse": lambda x, y: 255 - 255 * ((x, y) in ((15, 8), (10, 6))),
        "diag": lambda x, y: 255 * (x > y + 8),
        "vedge": lambda x, y: 255 * (x >= 15),
        "hedge": lambda x, y: 255 * (y >= 8),
        "const255": lambda x, y: 255,
        "ramp": lambda x, y: x * 8 + y * y,
    }
    for i, (n, f) in enumerate(adv.items()):
        frame(pattern(32, 16, f), cfg(32, 16, thr=0 if i % 3 == 0 else 1000), name=n)
    for w in (16, 17, 31, 32):
        frame(noise(w, 16, w), cfg(w, 16, thr=0), name=f"noise {w}x16")
    # k, threshold, MAX_CORNERS
    for k in (0, 1, 16383):
        frame(noise(32, 16, 100 + k), cfg(32, 16, thr=0, k=k), name=f"k {k}")
    frame(noise(32, 16, 7), cfg(32, 16, thr=0xFFFFFFFF), name="threshold max")
    frame(pattern(32, 16, adv["checker3"]), cfg(32, 16, thr=0x7FFFFFFF), name="threshold 2^31-1")
    for mc in (0, 1, 3):
        frame(noise(32, 16, 200 + mc), cfg(32, 16, thr=0, mc=mc), name=f"max_corners {mc}")
    # stalls: input gaps, backpressure on the 4-record FIFO
    for st in ((30, 30), (75, 0), (0, 75), (0, 95), (50, 90)):
        frame(noise(32, 16, 300 + st[0] + st[1]), cfg(32, 16, thr=0), stall=st, name=f"noise stalls {st}")
    frame(pattern(32, 16, adv["checker3"]), cfg(32, 16, thr=0), stall=(20, 60), name="checker3 stalls")
    # short and long transfers
    base = noise(32, 16, 400)
    for n in (1, 256, 511, 513, 529):
        pix = (base + noise(32, 1, 401))[:n]
        frame(pix, cfg(32, 16, thr=0), name=f"transfer of {n}")
    frame(base[:100], cfg(32, 16, thr=0), stall=(30, 30), name="short, stalls")
    # BAD configurations (and legal here, BAD in the model: compared with the core only)
    for w, h, k in ((0, 16, 2621), (33, 16, 2621), (32, 17, 2621), (32, 1, 2621), (1, 16, 2621),
                    (32, 16, 16384), (32, 16, 65535), (65536 + 32, 16, 2621)):
        frame(noise(40, 1, 500 + w + h),
              cfg(w, h, k=k), name=f"bad {w}x{h} k {k}")
    frame(noise(32, 16, 9), cfg(32, 16, thr=0), name="after bad")
    for w, h in ((2, 2), (8, 8), (5, 3), (32, 2), (2, 16), (13, 11)):
        frame(noise(w, h, 600 + w * h), cfg(w, h, thr=0), name=f"small {w}x{h}")
    # SOFT_RESET: with ENABLE (the rest dropped to TLAST), without (the core stops taking), in the
    # flush, under backpressure; CLEAR_COUNTERS; IRQ_EN off
    for at, ctrl, st in ((100, EN | IRQ_EN | SOFT, (0, 0)), (300, EN | SOFT, (30, 30)),
                         (200, SOFT, (0, 0)), (512, EN | IRQ_EN | SOFT, (0, 0)),
                         (480, EN | SOFT, (0, 90)), (0, EN | IRQ_EN | SOFT, (0, 0))):
        c = cfg(32, 16, thr=0)
        frame(noise(32, 16, 700 + at), c, stall=st, at=(at, ctrl), name=f"soft reset at {at}")
        frame(noise(32, 16, 800 + at), cfg(32, 16, thr=0), name=f"after soft reset at {at}")
    wr("CONTROL", EN | IRQ_EN | CLEAR); rd("FRAMES"); rd("SIZE_ERRORS"); rd("CONTROL")
    frame(noise(32, 16, 900), cfg(32, 16, thr=0, ctrl=EN), name="irq off")
    wr("CONTROL", EN | IRQ_EN); L("irq")
    frame(noise(24, 16, 901), cfg(24, 16, thr=0), stall=(10, 10), name="last")
    wr("CONTROL", 0)
    L("idle 50")
    for n in sorted(reg, key=lambda n: reg[n]):
        rd(n)
    # (appended after the sweep of hw/build/mutants.json, so that its results stand: a mutant's
    # first difference there is before this) SOFT_RESET with ENABLE written in the cycles around
    # the one its transfer's TLAST is taken: the drop must end at that TLAST, not run into the next
    for at in range(500, 513):
        frame(noise(32, 16, 1100 + at), cfg(32, 16, thr=0), at=(at, EN | IRQ_EN | SOFT), name=f"soft reset at {at}")
        frame(noise(32, 16, 1200 + at), cfg(32, 16, thr=0), name=f"after soft reset at {at}")
    # (appended after the sweep's 371 frames, so that their results stand; issue 18's survivors)
    # a byte a strobe keeps, with bit 7 set: 0xFF in every byte, then a write of 0 to the rest
    for n in ("WIDTH", "HEIGHT", "THRESHOLD", "K", "MAX_CORNERS"):
        for s_ in (0xE, 0xD, 0xB, 0x7):
            wr(n, 0xFFFFFFFF); wr(n, 0, s_); rd(n)
    # BREADY held high between writes (AXI allows it before BVALID): BVALID must fall after its
    # handshake, or the next write is never taken
    L("bready 1")
    for v in (0x11, 0x22, 0x33):
        wr("THRESHOLD", v); rd("THRESHOLD")
    frame(noise(32, 16, 1350), cfg(32, 16, thr=0), name="bready held high")
    L("bready 0")
    # transfers of 2 and 3 bytes: the core is idle when they arrive, so the input skid buffer's
    # second register holds beat 2, TLAST on it (a SHORT frame)
    for n in (2, 3):
        frame(noise(32, 16, 1300 + n)[:n], cfg(32, 16, thr=0), name=f"transfer of {n}")
    # THRESHOLD 2^b + 1000: its bit b decides whether corners of everyday scores (> 1000,
    # < 2^b + 1000) are reported
    for b in range(10, 32):
        frame(noise(32, 16, 1400 + b), cfg(32, 16, thr=(1 << b) + 1000, k=0), name=f"threshold 2^{b} + 1000")
    # ties: images symmetric about a half-pixel axis or point have equal scores in pairs, one
    # column, one row or one diagonal step apart: the NMS's strict (before) and non-strict (after)
    # comparisons decide which of the two is the corner
    srng = random.Random(19)
    for j in range(24):
        w, kind = (32, 31, 30, 29)[j % 4], ("x", "y", "point")[j % 3]
        ax, ay = srng.randrange(10, w - 9), srng.randrange(6, 11)  # the axes x = ax - 1/2, y = ay - 1/2
        base = [srng.choice((0, 255, srng.randrange(256))) for _ in range(w * 16)]

        def sym(x, y, base=base, w=w, kind=kind, ax=ax, ay=ay):
            mx = 2 * ax - 1 - x if kind != "y" else x
            my = 2 * ay - 1 - y if kind != "x" else y
            if 0 <= mx < w and 0 <= my < 16 and (my, mx) < (y, x):
                return base[my * w + mx]
            return base[y * w + x]
        frame(pattern(w, 16, sym), cfg(w, 16, thr=0, k=srng.choice((0, 1, 2621, 16383))), name=f"ties {kind} {j}")
    # low-contrast corners (one quadrant c brighter, a 1-level texture): scores f0 in [2^10, 2^11)
    # (c 32..36) and [2^14, 2^15) (c 61..70), where the fit's rounding shift s = bitlen(f0) - 14
    # is 0 and 1: its rounding of the sums' odd values, and the bit lengths by byte
    lrng = random.Random(20)
    for j in range(48):
        c = lrng.choice((32, 33, 34, 35, 36)) if j % 2 else lrng.randrange(61, 71)
        px, py, o = lrng.randrange(8, 24), lrng.randrange(6, 10), j % 4
        bg = lrng.randrange(0, 255 - c - 1)
        tex = random.Random(2000 + j)
        quad = [bg + c * (((x >= px) ^ (o & 1)) and ((y >= py) ^ (o >> 1))) + tex.randrange(2)
                for y in range(16) for x in range(32)]
        frame(quad, cfg(32, 16, thr=0, k=lrng.choice((0, 1, 2621, 8000))), name=f"low-contrast corner {c} {j}")
    # SOFT_RESET (without ENABLE: the end-of-frame record at once) in the cycles after a corner
    # record fills the record FIFO's 2 places under backpressure (the input stops there, so the
    # write follows the beat it stopped at): the aborted frame's end-of-frame record is pushed
    # regardless of room, the FIFO holds 3 (its count's bit 1 on the way down)
    bars = lambda x, y: 255 * (x >= 6 and x % 4 == 2 and 6 <= y <= 9)  # 10 corners, 4 slots apart
    frame(pattern(32, 16, bars), cfg(32, 16, thr=0), name="bars")
    for at in range(448, 512):
        frame(pattern(32, 16, bars), cfg(32, 16, thr=0), stall=(0, 99), at=(at, SOFT), name=f"soft reset at {at}, FIFO full")
        frame(noise(32, 16, 1500 + at), cfg(32, 16, thr=0), name=f"after soft reset at {at}, FIFO full")
    # a hardware reset after a write of WIDTH, HEIGHT or K (the AXI-Lite slave's address and data
    # registers keep it): the range checks must be those of the reset values (WIDTH, HEIGHT 0:
    # BAD; K 2621: legal), then the other registers written
    for last in ("HEIGHT", "WIDTH", "K"):
        wr("WIDTH", 32); wr("HEIGHT", 16); wr("K", 100); wr(last, {"WIDTH": 32, "HEIGHT": 16, "K": 16384}[last])
        L("reset 4")
        c = dict(w=0 if last == "WIDTH" else 32, h=0 if last == "HEIGHT" else 16, thr=R["REG_THRESHOLD_RESET"],
                 k=R["REG_K_RESET"], mc=R["REG_MAX_CORNERS_RESET"])
        for n in ("WIDTH", "HEIGHT"):
            if n != last:
                wr(n, c[n[0].lower()])
        wr("CONTROL", EN | IRQ_EN)
        frame(noise(32, 16, 1600), c, name=f"after reset, {last} written before it")
    # the search's finds (see hunt; stall seed i as in the search): each the frame a survivor was
    # first killed in there (hunt2(147) kills hunt(1141)'s mutant too, found first)
    for fam_, i in (("hunt", 638), ("hunt", 1141), ("hunt2", 147), ("hunt3", 141)):
        name, w, h, pix, thr, k, mc, st = {"hunt": hunt, "hunt2": hunt2, "hunt3": hunt3}[fam_](i)
        frame(pix, cfg(w, h, thr=thr, k=k, mc=mc), stall=st, seed=i, name=f"{fam_}({i}): {name}")
    # two transfers back to back (as a DMA queue sends them): the second's first beat is waiting
    # when the first's end-of-frame record leaves S_RUN, so the core starts it in S_IDLE's first
    # cycle; both frames' records are checked against harrier-sim
    for j, (w, img) in enumerate(((32, None), (32, "skimage_camera.png"), (24, None))):
        first = noise(w, 16, 1700 + j) if img is None else gray(a.expect, a.images, a.out, img, 30, 40, w, 16)
        frame(first, cfg(w, 16, thr=0), then=noise(w, 16, 1750 + j), name=f"back to back {j}")
    # the range checks bit by bit (the second sweep's survivors, issue 18): every power of two
    # above MAX and one past it, HEIGHT 2^b (b 5..15) and WIDTH 2^b (b 6..15), each BAD, then a
    # legal frame
    for b in range(5, 16):
        for w, h in [(32, 1 << b), (32, (1 << b) + 1)] + ([((1 << b), 16), ((1 << b) + 1, 16)] if b >= 6 else []):
            frame(noise(40, 1, 1800 + b + w), cfg(w, h), name=f"bad {w}x{h}")
    frame(noise(32, 16, 1900), cfg(32, 16, thr=0), name="after the range checks")
    # STATUS writes that must leave DONE set: DONE 0 with its byte's strobe, DONE 1 without it,
    # each read back (the W1C's conditions one by one)
    def keep_done():
        wr("STATUS", 0); rd("STATUS"); wr("STATUS", DONE, 0xE); rd("STATUS"); wr("STATUS", ~DONE); rd("STATUS")
    frame(noise(32, 16, 1910), cfg(32, 16, thr=0), name="status writes that keep DONE", before=keep_done)
    # registers read mid-frame (BUSY, the counters before the end-of-frame record), and frames
    # 15 rows high (H - 7 even: the NMS's row limit's low bit), with corners on every row
    for j, (beat, n) in enumerate(((0, "STATUS"), (100, "STATUS"), (511, "STATUS"), (300, "CYCLES"),
                                   (400, "DETECTED"), (450, "FRAMES"))):
        frame(noise(32, 16, 1920 + j), cfg(32, 16, thr=0), read=(beat, n), name=f"{n} read at beat {beat}")
    for j in range(4):
        frame(noise(32, 15, 1930 + j), cfg(32, 15, thr=0), name=f"noise 32x15 {j}")
    # a register written mid-frame (K to 16384, BAD): the frame keeps the K and the BAD flag it
    # latched at its start; the next frame, configured again, runs
    frame(noise(32, 16, 1940), cfg(32, 16, thr=0), write=(200, "K", 16384), name="K written mid-frame")
    frame(noise(32, 16, 1941), cfg(32, 16, thr=0), name="after K written mid-frame")
    # SIZE_ERRORS past 16 (its bit 4) since the last CLEAR_COUNTERS, then every register read
    for j in range(17):
        frame(noise(32, 16, 1950 + j)[:100 + j], cfg(32, 16, thr=0), name=f"short frame {j}")
    for n in sorted(reg, key=lambda n: reg[n]):
        rd(n)
    # the second sweep's search find (gen.py candidates --family hunt --first 5000 --count 1500)
    name, w, h, pix, thr, k, mc, st = hunt(5034)
    frame(pix, cfg(w, h, thr=thr, k=k, mc=mc), stall=st, seed=5034, name=f"hunt(5034): {name}")
    # (appended for the sweep of hw/build/mutants-issue20.json, after every earlier observation,
    # so that each earlier kill stands; its survivors) the search's finds (candidates 0..599 of
    # each family, each survivor run against them): hunt(365) (the fit's shift from byte 2 of
    # f0; the NMS row memory written with its enable inverted), hunt2(565) (lane A's rounding
    # constant's bit 5), hunt3(38) (byte 2's bit length)
    for fam_, i in (("hunt", 365), ("hunt2", 565), ("hunt3", 38)):
        name, w, h, pix, thr, k, mc, st = {"hunt": hunt, "hunt2": hunt2, "hunt3": hunt3}[fam_](i)
        frame(pix, cfg(w, h, thr=thr, k=k, mc=mc), stall=st, seed=i, name=f"{fam_}({i}): {name}")
    # SOFT_RESET written with ENABLE while idle, the last write before the frame: one pulse (no
    # frame to abort), so the frame that follows runs whole
    frame(noise(32, 16, 2000), cfg(32, 16, thr=0, ctrl=EN | IRQ_EN | SOFT), name="SOFT_RESET with ENABLE while idle")
    # the fin slot reaching the record packer while the FIFO has no room: bars whose last corner
    # (23, 9) = (W - 9, H - 7) is pushed two slots before the fin, onto one record (99%
    # backpressure): ce waits for room with r_fin pending
    frame(pattern(32, 16, lambda x, y: 255 * (x >= 6 and x % 4 == 3 and 6 <= y <= 9)), cfg(32, 16, thr=0),
          stall=(0, 99), seed=1, name="bars, the fin waits for room")
    # a one-cycle hardware reset at a transfer's last beat under 97% backpressure (harness.cpp
    # `frame F reset BEATS N`: the command ends there, no end-of-frame record; not checked
    # against the model): a record's second beat may wait in the serializer, and must not go
    # out after the reset; then the registers are read as after() reads them
    for j in range(6):
        cfg(32, 16, thr=0)
        fn = f"rst{j}.bin"
        open(os.path.join(a.out, "frames", fn), "wb").write(bytes(noise(32, 16, 2100 + j)))
        L(f"stall 0 97 {2100 + j}")
        L("taps 32 16")
        rd("FRAMES")
        L(f"frame frames/{fn} reset 512 1")
        after()
    # corners for the fit's survivors, found by a search that ran an emulation of the fit
    # (bit-exact with harrier-sim's records) against each mutant: noisy checkers of 1..8-pixel
    # squares (chk) and a hill-climbed binary image (scores up to 7.7e6 at k 0) with a few pixels
    # changed (climbed), four-level quadrants (quad): rounding ties and sign flips of the sums,
    # dx < 0 with dy < 0, den = 0, den's, qa's and |num|'s low bits, the rounding constant at
    # s = 8, the divider's subtrahends at stages 4 and 6
    def chk(i):
        r = random.Random(i * 7 + 2)
        per = r.choice((1, 2, 3, 4, 5, 6, 7, 8))
        ox, oy = r.randrange(per), r.randrange(per)
        lv = (r.randrange(0, 80), r.randrange(170, 256))
        pix = [lv[((x + ox) // per + (y + oy) // per) & 1] for y in range(16) for x in range(32)]
        for _ in range(r.randrange(0, 60)):
            j = r.randrange(512)
            pix[j] = max(0, min(255, pix[j] + r.randrange(-80, 81)))
        return pix, r.choice((0, 0, 1, 100, 2621, 16383))
    climb = ["..###.#####..##.#.#########.##..", "....####..#.##.#...##..#.#.##..#",
             "#...##..#.###...##...#..#..####.", "#.#.#................#.###...##.",
             ".#.#.#...#...........#####..####", "..####...#...........#...######.",
             ".#...#...#...........#.#######.#", "#..###.........###...#...#.#.#..",
             "#.....#.##....#####....###.#...#", ".#..#.#.##....######..##..#.###.",
             ".##.#..##......#####.#..#...#.##", "#.....###.......####.#.##.#..###",
             ".#.#.###.............###....#...", "#..#.....#.............##..#.#.#",
             "##.##...#.....####....##.###.#.#", "####..#..#.###...##.#..##.#..#.."]

    def climbed(i):
        r = random.Random(i)
        q = [255 * (ch == "#") for row in climb for ch in row]
        for _ in range(r.randrange(0, 40)):
            j = r.randrange(512)
            q[j] = r.choice((0, 255, 255 - q[j], r.randrange(256)))
        return q, r.choice((0, 0, 1, 100, 2621))
    def quad(i):  # four levels, a few pixels changed, k mostly high (|num| and den's extremes)
        r = random.Random(i * 7 + 2)
        lvq = [r.randrange(256) for _ in range(4)]
        px, py = r.randrange(8, 24), r.randrange(6, 10)
        pix = [lvq[(x >= px) + 2 * (y >= py)] for y in range(16) for x in range(32)]
        for _ in range(r.randrange(0, 30)):
            j = r.randrange(512)
            pix[j] = r.randrange(256)
        return pix, r.choice((16383, 12000, 8000, 2621, 0))
    for gen_, i in ((chk, 11), (chk, 581), (chk, 892), (chk, 1372), (climbed, 1149), (quad, 1740),
                    (quad, 3451), (quad, 4462), (chk, 3545), (quad, 13036)):
        pix, k = gen_(i)
        frame(pix, cfg(32, 16, thr=0, k=k), name=f"{gen_.__name__}({i})")
    # the record FIFO full (4 words): the bars' records under 99% backpressure, then two 1-byte
    # transfers right behind (`then`) made BAD by K written to 16384 at the first's beat 100
    # (each latches K at its first byte): their end-of-frame records are pushed with no room
    # needed, onto the bars' (compared with the unmutated core only)
    open(os.path.join(a.out, "frames", "full_a.bin"), "wb").write(bytes(pattern(32, 16, bars)))
    open(os.path.join(a.out, "frames", "full_b.bin"), "wb").write(bytes([5]))
    open(os.path.join(a.out, "frames", "full_c.bin"), "wb").write(bytes([6]))
    for j in range(3):
        cfg(32, 16, thr=0)
        L(f"stall 0 99 {j + 1}")
        L("taps 32 16")
        rd("FRAMES")
        L(f"frame frames/full_a.bin set 100 {reg['K']:x} 4000 then frames/full_b.bin then frames/full_c.bin")
        after()
    # SIZE_ERRORS past 255 (its bit 8) since the last reset (the hardware resets above): 270
    # transfers of one byte (each a SHORT frame), then the counters read
    cfg(32, 16, thr=0)
    open(os.path.join(a.out, "frames", "one.bin"), "wb").write(bytes([9]))
    L("stall 0 0 1")
    L("taps 32 16")
    for j in range(270):
        L("frame frames/one.bin")
    for n in ("SIZE_ERRORS", "FRAMES", "STATUS"):
        rd(n)
    if a.grid:
        grid_frames(a, R, wr, rd, cfg, frame, noise, pattern, EN, IRQ_EN, SOFT, L=L)
    # (appended after the sweep of hw/build/mutants-issue20.json, after every earlier observation,
    # so that each earlier kill stands; its survivors) a corner whose x offset sits at a rounding
    # edge of the quotient, with dx dy >= 2^31 (den's bit 17 matters), found by a search that
    # emulated the scores and the fit over 110,000 frames (four levels, a few pixels changed)
    def quad2(i):
        r = random.Random(77000 + i)
        lvq = [r.randrange(256) for _ in range(4)]
        px, py = r.randrange(8, 24), r.randrange(6, 10)
        pix = [lvq[(x >= px) + 2 * (y >= py)] for y in range(16) for x in range(32)]
        for _ in range(r.randrange(0, 30)):
            v, y, x = r.randrange(256), r.randrange(16), r.randrange(32)
            pix[y * 32 + x] = v
        return pix, r.choice((0, 0, 1, 100, 2621, 8000, 16383))
    pix, k = quad2(206974)
    frame(pix, cfg(32, 16, thr=0, k=k), name="quad2(206974)")
    checks[-1]["first"] = True  # (the full_a chains' last end-of-frame records come out first)
    # a corner of score 4,418,827 >= 2^22 (the fit's shift s = 9) with Dx < 0 (its centre column
    # weaker than its sides: no maximum, zero offsets), from a simulated annealing of a 15x15
    # binary patch on an emulation of the scores, centred at (15, 8) in a dark frame, k 0
    sa = ["#...###..#####.", "..###..#..#.#..", "##...........##", "##.#.#.#..####.", "#....#.#.#..#.#",
          "##...#####...#.", "#....#####..#..", "#....#####.....", "..#...###....##", "..##.........##",
          "..#.#.....##.##", "...#.....#.#..#", "..###..........", ".###..#..#.##.#", ".#......####.#."]
    frame(pattern(32, 16, lambda x, y: 255 * (8 <= x <= 22 and 1 <= y <= 15 and sa[y - 1][x - 8] == "#")),
          cfg(32, 16, thr=0, k=0), name="annealed patch, Dx < 0 at s = 9")
    # the record FIFO full (as the full_a chains)
    # with a corner record at its head whose x offset is negative (the FIFO word's bit 40,
    # off_x[8], set): bars with a dimmer column left of each, 99% backpressure, the two BAD
    # 1-byte transfers behind; while the FIFO is full nothing may write its head word. The first
    # transfer's records are checked against harrier-sim (the BAD ones with the core only)
    bars_l = lambda x, y: 255 * (x >= 6 and x % 4 == 2 and 6 <= y <= 9) or 64 * (x >= 6 and x % 4 == 1 and 6 <= y <= 9)
    open(os.path.join(a.out, "frames", "full_d.bin"), "wb").write(bytes(pattern(32, 16, bars_l)))
    c = cfg(32, 16, thr=0)
    L("stall 0 99 1")
    L("taps 32 16")
    rd("FRAMES")
    idx = len([x for x in lines if x.startswith("frame ")])
    L(f"frame frames/full_d.bin set 100 {reg['K']:x} 4000 then frames/full_b.bin then frames/full_c.bin")
    checks.append(dict(frame=idx, file="full_d.bin", stalls=[0, 99], name="bars, dim left columns, FIFO full",
                       then=None, first=True, **c))
    after()
    # a slow master (harness.cpp `bdelay`): BREADY
    # 1 and 2 cycles after the write's handshakes, BVALID must stay up until it; a one-cycle
    # hardware reset in the cycle after a read is accepted (`rreset`): the reset cancels the read,
    # no RVALID after it; then every register read
    for d in (1, 2):
        L(f"bdelay {d}")
        wr("THRESHOLD", 0x44 + d); rd("THRESHOLD")
    L("bdelay 0")
    L(f"rreset {reg['THRESHOLD']:x} 1")
    for n in sorted(reg, key=lambda n: reg[n]):
        rd(n)
    open(os.path.join(a.out, "script.txt"), "w").write("\n".join(lines) + "\n")
    json.dump(checks, open(os.path.join(a.out, "checks.json"), "w"), indent=1)
    print(f"gen.py: {nframe[0]} frames, {len(checks)} checked against harrier-sim, {len(lines)} commands")


def candidates(a):
    R = register_map(os.path.join(a.rtl, "harris_regs.vh"))
    reg = {n[4:]: v for n, v in R.items() if n.startswith("REG_") and not n.endswith("_RESET")}
    fam = {"hunt": hunt, "hunt2": hunt2, "hunt3": hunt3}[a.family]
    os.makedirs(os.path.join(a.out, "frames"), exist_ok=True)
    lines = ["reset 4"]
    for i in range(a.first, a.first + a.count):
        name, w, h, pix, thr, k, mc, st = fam(i)
        open(os.path.join(a.out, "frames", f"c{i}.bin"), "wb").write(bytes(pix))
        for n, v in (("WIDTH", w), ("HEIGHT", h), ("THRESHOLD", thr), ("K", k), ("MAX_CORNERS", mc),
                     ("CONTROL", (1 << R["CONTROL_ENABLE_LSB"]) | (1 << R["CONTROL_IRQ_EN_LSB"]))):
            lines.append(f"w {reg[n]:x} {v:x} f")
        lines += [f"stall {st[0]} {st[1]} {i}", f"taps {w} {h}", f"frame frames/c{i}.bin",
                  f"r {reg['STATUS']:x}", f"w {reg['STATUS']:x} {1 << R['STATUS_DONE_LSB']:x} f"]
    open(os.path.join(a.out, "script.txt"), "w").write("\n".join(lines) + "\n")
    print(f"gen.py: {a.count} {a.family} candidates from {a.first}")


def check(a):
    checks = json.load(open(os.path.join(a.out, "checks.json")))
    log = open(a.log).read().split("\n")
    frames, cur, last_frames_read = [], None, None
    prev = None
    for ln in log:
        if ln.startswith("# frame "):
            cur = dict(beats=[], frames_before=last_frames_read)
            frames.append(cur)
        elif ln.startswith("b ") and cur is not None:
            cur["beats"].append(int(ln.split()[1], 16))
        elif ln.startswith("rd ") and prev == "# r 2c":
            last_frames_read = int(ln.split()[1], 16)
        elif ln.startswith("taken"):
            cur = None
        elif ln.startswith("timeout"):
            sys.exit(f"gen.py check: the unmutated core timed out: {ln}")
        if ln.startswith("# "):
            prev = ln
    bad = 0
    for c in checks:
        fr = frames[c["frame"]]
        pix = open(os.path.join(a.out, "frames", c["file"]), "rb").read()
        fb = fr["frames_before"]
        beats = fr["beats"]
        if c.get("first"):  # earlier transfers' end-of-frame records still in flight come out first
            while len(beats) >= 2 and beats[1] >> 56 == 0xEF and beats[0] & 0xFFFFFFFF == fb:
                beats, fb = beats[2:], fb + 1
        want = bytearray(expect_run(a.expect, pix, c["w"], c["h"], c["thr"], c["k"], c["mc"], fb))
        if c.get("then"):  # the second transfer: the next frame number, the same registers
            pix2 = open(os.path.join(a.out, "frames", c["then"]), "rb").read()
            want += expect_run(a.expect, pix2, c["w"], c["h"], c["thr"], c["k"], c["mc"], fr["frames_before"] + 1)
        got = bytearray(b"".join(v.to_bytes(8, "little") for v in beats))
        if c.get("first"):  # transfers behind it (BAD, compared with the core only): the first's records
            got = got[:len(want)]
        # cycles (SPEC.md §6): the model's is the ideal count; exact only without stalls, and
        # not for a long transfer (its flush runs while the extra beats are dropped)
        if (c["stalls"] != [0, 0] or len(pix) > c["w"] * c["h"]) and len(got) >= 16 and len(want) >= 16:
            got[-8:-4] = bytes(4); want[-8:-4] = bytes(4)
        if got != want:
            bad += 1
            print(f"gen.py check: frame {c['frame']} ({c['name']}): {len(got)} bytes, model {len(want)}")
    if bad:
        sys.exit(f"gen.py check: {bad} of {len(checks)} frames differ from harrier-sim")
    print(f"gen.py check: {len(checks)} frames equal harrier-sim's records "
          f"({sum(len(frames[c['frame']]['beats']) for c in checks) // 2} records)")


def grid_frames(a, R, wr, rd, cfg, frame, noise, pattern, EN, IRQ_EN, SOFT, L=None):
    """The per-cell grid's frames (run.sh --grid: the GRID = 1 build at 64x48; SPEC.md §5b),
    after the others (which run with GRID = 0 through the unit's bypass). harrier-sim's grid
    adapts over a sequence, which `expect run` does not carry: these are compared with the
    unmutated core only, which hw/harrier-rtl/tests/cosim.rs holds to the model over
    sequences. The thresholds that decide a corner are set from the model's scores (`expect
    run` at THRESHOLD 0): a threshold one below or at a corner's score, before and after each
    adaptation step (lowered, floored, raised, capped), and each key field's bits changed
    after an adaptation (the thresholds must start again)."""
    K0 = R["REG_K_RESET"]
    W, H = GRID_MAX_W, GRID_MAX_H

    def greg(cols, rows, k):
        return (cols << R["GRID_COLS_LSB"]) | (rows << R["GRID_ROWS_LSB"]) | (k << R["GRID_PER_CELL_LSB"])

    def gcfg(w, h, g, thr=0, mc=R["REG_MAX_CORNERS_RESET"], ctrl=EN | IRQ_EN, k=K0):
        c = cfg(w, h, thr=thr, k=k, mc=mc, ctrl=ctrl)
        wr("GRID", greg(*g)); rd("GRID")
        return c

    def gframe(*args, **kw):
        frame(*args, check=False, **kw)

    def photo(j, w=W, h=H):
        img = ("skimage_camera.png", "scipy_ascent.png", "skimage_astronaut.png", "skimage_coins.png")[j % 4]
        return gray(a.expect, a.images, a.out, img, (40 + 37 * j) % 250, (30 + 23 * j) % 200, w, h)

    def scores(pix, w, h, k=K0):
        """The model's candidates' scores, strongest first (THRESHOLD 0, no cap)."""
        b = expect_run(a.expect, pix, w, h, 0, k, 1 << 20, 0)
        recs = [b[i:i + 16] for i in range(0, len(b), 16)]
        return sorted((int.from_bytes(r[8:12], "little", signed=True) for r in recs if r[15] == 0xC1),
                      reverse=True)

    rd("CAPS")
    blank = [90] * (W * H)
    checker = pattern(W, H, lambda x, y: 220 if (x // 3 + y // 3) % 2 else 30)
    binary = pattern(W, H, lambda x, y: 255 * (random.Random(x * 977 + y).random() < 0.5))
    # shapes: one cell, a row or a column of cells, 16x16 (cells of 4x3 px), sizes that do not
    # divide, every K
    shapes = ((1, 1, 1), (1, 1, 8), (2, 1, 3), (4, 2, 2), (8, 4, 1), (16, 16, 8), (3, 5, 3),
              (16, 1, 1), (1, 16, 2), (5, 3, 4), (7, 2, 8), (9, 9, 5), (11, 13, 6), (16, 15, 7))
    for j, g in enumerate(shapes):
        gframe(noise(W, H, 3000 + j), gcfg(W, H, g), name=f"grid {g} noise")
        gframe(photo(j), gcfg(W, H, g, thr=50), name=f"grid {g} photo")
    gframe(photo(5, 40, 30), gcfg(40, 30, (6, 7, 3)), name="grid 40x30")
    gframe(photo(6, 17, 17), gcfg(17, 17, (16, 16, 1)), name="grid 17x17, cells of 2x2")
    gframe(checker, gcfg(W, H, (4, 2, 4)), name="grid checker: equal scores, the earliest stays")
    gframe(checker, gcfg(W, H, (8, 8, 1)), name="grid checker, one a cell")
    # adaptation in bulk: blank frames lower every cell to the floor (THRESHOLD/64); textured
    # ones raise the busy cells towards 4·THRESHOLD, one step a frame
    for j in range(17):
        gframe(blank, gcfg(W, H, (4, 3, 2), thr=640), name=f"grid blank {j}: lowered")
    for j in range(3):
        gframe(photo(j), gcfg(W, H, (4, 3, 2), thr=640), name=f"grid photo {j} after the floor")
    for j in range(14):
        gframe(noise(W, H, 3100 + j % 3), gcfg(W, H, (3, 2, 1), thr=8), name=f"grid noise {j}: raised")
    gframe(photo(7), gcfg(W, H, (3, 2, 1), thr=8), name="grid photo after the raises")

    # exact thresholds: one cell keeping one corner, the strongest of F (score s); the frame
    # before F adapts the cell (the same key: it starts no new sequence)
    for jF in range(8, 60):  # a textured crop
        F = photo(jF)
        sF = scores(F, W, H)
        if len(sF) >= 4 and sF[0] > 1000:
            break
    else:
        sys.exit("gen.py: no textured crop for the grid's threshold frames")
    s = sF[0]
    one = (1, 1, 1)

    def seq(name, thr, before, n_before=1):
        for _ in range(n_before):
            gframe(before, gcfg(W, H, one, thr=thr), name=f"{name}: adapting")
        gframe(F, gcfg(W, H, one, thr=thr), name=name)
        gframe(blank, gcfg(W, H, (2, 2, 2), thr=thr), name=f"{name}: a new key")

    for t in (s - 1, s):                                    # the gate: score > T
        seq(f"gate at {t}, s {s}", t, F, 0)
    lowered = [t for t in range(s, 2 * s) if t - t // 4 in (s - 1, s)]
    for t in lowered[:2]:                                  # T - T/4, once
        seq(f"lowered from {t}, s {s}", t, blank)
    floored = [t for t in range(64 * (s - 1), 64 * (s + 1))][::63][:3]
    for t in floored:                                      # THRESHOLD/64, after 17 lowerings
        seq(f"floored from {t}, s {s}", t, blank, 17)
    nb = scores(binary, W, H)
    raised = [t for t in range(s // 2, s) if t + max(t // 8, 1) in (s - 1, s)]
    for t in raised[:2]:                                   # T + T/8, once (binary noise: > 4)
        assert sum(v > t for v in nb) > 4, "gen.py: the binary noise has too few corners"
        seq(f"raised from {t}, s {s}", t, binary)
    for t in ((s - 1) // 4, s // 4):                       # 4·THRESHOLD, after 13 raisings
        if sum(v > t for v in nb) > 4:
            seq(f"capped at 4x{t}, s {s}", t, binary, 13)
    for t in (1, 2, 7, 9):                                 # max(T/8, 1): small thresholds
        seq(f"raised by one from {t}", t, binary, 3)
    # the same sequences at a width below 64 (WIDTH's bit 6 clear) and with 8..15 columns,
    # rows and K 5 (the key compares' other bits): a kept key must not start again
    for w, g in ((48, one), (W, (10, 1, 1)), (W, (1, 12, 1)), (W, (9, 9, 5))):
        sW = scores(photo(jF, w, H), w, H)[0]
        t = next(t for t in range(sW, 2 * sW) if t - t // 4 == sW - 1)  # lowered, sW passes
        for pix, name in ((blank[:w * H], "blank"), (photo(jF, w, H), "photo")):
            gframe(pix, gcfg(w, H, g, thr=t), name=f"kept key {w}x{H} {g}: {name}")
        gframe(blank, gcfg(W, H, (2, 2, 2), thr=t), name="a new key")

    # each key field's bits: adapted (lowered once), then one bit changed; the thresholds must
    # start again at THRESHOLD (T0 = s' + 1: restarted, nothing passes; kept, s' passes)
    def key_change(name, old, new):
        (w0, h0, g0, t0), (w1, h1, g1, t1) = old, new
        pix1 = photo(jF, w1, h1)
        gframe(photo(jF, w0, h0), gcfg(w0, h0, g0, thr=t0), name=f"{name}: before")
        gframe(pix1, gcfg(w1, h1, g1, thr=t1), name=f"{name}: after")

    def top(w, h):
        return scores(photo(jF, w, h), w, h)[0] + 1

    w0, h0 = 48, 40
    for b in range(6):
        w1 = w0 ^ (1 << b)
        if 16 <= w1 <= W:
            t = top(w1, h0)
            key_change(f"width {w0} -> {w1}", (w0, h0, one, t), (w1, h0, one, t))
    for b in range(6):
        h1 = h0 ^ (1 << b)
        if 16 <= h1 <= H:
            t = top(w0, h1)
            key_change(f"height {h0} -> {h1}", (w0, h0, one, t), (w0, h1, one, t))
    t = top(w0, h0)
    for g0, g1 in (((5, 6, 5), (4, 6, 5)), ((5, 6, 5), (7, 6, 5)), ((5, 6, 5), (1, 6, 5)),
                   ((5, 6, 5), (13, 6, 5)), ((5, 6, 5), (5, 7, 5)), ((5, 6, 5), (5, 4, 5)),
                   ((5, 6, 5), (5, 2, 5)), ((5, 6, 5), (5, 14, 5)), ((5, 6, 5), (5, 6, 4)),
                   ((5, 6, 5), (5, 6, 7)), ((5, 6, 5), (5, 6, 1)), ((16, 16, 8), (16, 16, 7))):
        key_change(f"grid {g0} -> {g1}", (w0, h0, g0, t), (w0, h0, g1, t))
    # THRESHOLD's bits: T0 a multiple of 2^m above s'; its zero bits set one at a time
    m = max(1, (t // 8).bit_length() - 1)
    t0 = ((t >> m) + 1) << m
    for b in [b for b in range(32) if not t0 >> b & 1][:20]:
        key_change(f"THRESHOLD {t0} -> {t0 | 1 << b}", (w0, h0, one, t0), (w0, h0, one, t0 | 1 << b))

    # MAX_CORNERS below the kept count, and 0
    for mc in (0, 1, 3, 5, 17):
        gframe(noise(W, H, 3300 + mc), gcfg(W, H, (4, 3, 2), mc=mc), name=f"grid, MAX_CORNERS {mc}")
    # bad grids are BAD_CONFIG (COLS 17, ROWS 0 or 17, PER_CELL 0 or 9), then a good frame
    for g in ((17, 1, 1), (1, 0, 1), (1, 17, 1), (2, 2, 0), (2, 2, 9), (31, 31, 15), (0, 3, 3)):
        gframe(noise(W, H, 3400), gcfg(W, H, g), name=f"bad grid {g}")
        gframe(noise(W, H, 3401), gcfg(W, H, (4, 3, 2)), name=f"after bad grid {g}")
    # short and long frames, output and input stalls, back to back, a grid frame then none
    gframe(noise(W, H, 3500)[:1500], gcfg(W, H, (4, 3, 2)), name="grid short frame")
    gframe(noise(W, H, 3501) + noise(8, 8, 3502), gcfg(W, H, (4, 3, 2)), name="grid long frame")
    for j, st in enumerate(((30, 30), (0, 90), (75, 0), (50, 99))):  # (the harness waits 8 cycles a beat)
        gframe(noise(W, H, 3600 + j), gcfg(W, H, (8, 6, 2)), stall=st, name=f"grid under stalls {st}")
    gframe(noise(W, H, 3700), gcfg(W, H, (4, 3, 2)), then=noise(W, H, 3701), name="grid back to back")
    gframe(noise(W, H, 3702), gcfg(W, H, (4, 3, 2)), stall=(0, 95), then=noise(W, H, 3703),
           name="grid back to back, output stalled")
    gframe(noise(W, H, 3704), gcfg(W, H, (0, 0, 0)), name="no grid after a grid frame")
    # a frame without the grid, its records still in the FIFO (output stalled) when a grid
    # frame starts behind it: they pass through first (`lead`); and the other way round
    for st in ((0, 95), (0, 99)):
        gframe(noise(W, H, 3710), gcfg(W, H, (0, 0, 0)), stall=st, name=f"no grid, stalled {st}")
        gframe(noise(W, H, 3711), gcfg(W, H, (4, 3, 2)), stall=st, name=f"grid behind it {st}")
        gframe(noise(W, H, 3712), gcfg(W, H, (0, 0, 0)), stall=st, name=f"no grid behind a grid frame {st}")
    # back to back, GRID written at the first transfer's last beat (each latches its own at its
    # first pixel), the output stalled: the first's records are still in the FIFO when the
    # second starts (a grid frame behind one without: `lead`; and the other way round)
    for st in ((0, 90), (0, 97), (0, 99)):
        for g0, g1 in (((0, 0, 0), (4, 3, 2)), ((4, 3, 2), (0, 0, 0)), ((4, 3, 2), (2, 2, 1))):
            gframe(noise(W, H, 3720), gcfg(W, H, g0), stall=st, setreg=(W * H - 300, "GRID", greg(*g1)),
                   then=noise(W, H, 3721), name=f"back to back {g0} then {g1}, stalled {st}")
            gframe(noise(W, H, 3722), gcfg(W, H, g1), name=f"after back to back {g0} then {g1}")
    # registers read mid-frame, SOFT_RESET in a grid frame (the bands so far go out), GRID
    # written mid-frame (the frame keeps the grid it latched)
    for j, (beat, n) in enumerate(((600, "DETECTED"), (1500, "CORNERS"), (3071, "STATUS"), (2000, "CYCLES"))):
        gframe(noise(W, H, 3800 + j), gcfg(W, H, (4, 3, 2)), read=(beat, n), name=f"grid, {n} read at {beat}")
    for j, (at, ctrl, st) in enumerate(((900, EN | IRQ_EN | SOFT, (0, 0)), (1800, SOFT, (0, 0)),
                                        (2500, EN | SOFT, (0, 90)), (3000, SOFT, (0, 99)))):
        gframe(noise(W, H, 3900 + j), gcfg(W, H, (4, 3, 2)), stall=st, at=(at, ctrl),
               name=f"grid, soft reset at {at}")
        gframe(noise(W, H, 3910 + j), gcfg(W, H, (4, 3, 2)), name=f"after the soft reset at {at}")
    gframe(noise(W, H, 3950), gcfg(W, H, (4, 3, 2)), write=(1000, "GRID", greg(1, 1, 8)),
           name="GRID written mid-frame")
    gframe(noise(W, H, 3951), gcfg(W, H, (1, 1, 8)), name="after GRID written mid-frame")
    for n in ("STATUS", "FRAMES", "CORNERS", "DETECTED", "GRID", "CAPS"):
        rd(n)

    # (appended after the grid sweep of hw/build/mutants-grid.json, so that its kills stand: its
    # survivors) the model's candidates with their pixels, strongest first
    def cands(pix, w, h):
        b = expect_run(a.expect, pix, w, h, 0, K0, 1 << 20, 0)
        recs = [b[i:i + 16] for i in range(0, len(b), 16)]
        return sorted(((int.from_bytes(r[8:12], "little", signed=True), int.from_bytes(r[0:2], "little"),
                        int.from_bytes(r[2:4], "little")) for r in recs if r[15] == 0xC1), reverse=True)

    # a kept threshold with bit 19 set (the cell's, not THRESHOLD): T1 = 752,000 (bit 15 clear)
    # after one lowering, then the binary noise, one of whose candidates lies in (T1, T1 + 2^15]
    t1 = 752000
    assert t1 >> 19 & 1 and not t1 >> 15 & 1 and any(t1 < v <= t1 + (1 << 15) for v in nb)
    t0 = next(t for t in range(t1, 2 * t1) if t - t // 4 == t1)
    gframe(blank, gcfg(W, H, one, thr=t0), name=f"lowered to {t1}")
    gframe(binary, gcfg(W, H, one, thr=t0), name=f"kept at {t1}: binary noise")
    # equal odd scores (a checker of 4-pixel squares: every candidate 723,865): the earliest
    # stays, the cell's lowest kept score is odd
    tie = pattern(W, H, lambda x, y: 220 if (x // 4 + y // 4) % 2 else 30)
    st4 = scores(tie, W, H)
    assert st4[0] % 2 and st4.count(st4[0]) > 4
    for g in ((1, 1, 1), (2, 2, 2), (4, 3, 8)):
        gframe(tie, gcfg(W, H, g), name=f"grid checker of equal odd scores {g}")
    # fewer rows after more: a frame of 2 rows of cells, then a blank one (no candidate) of 4
    # rows, then F with the 4 rows' key: every row's threshold lowered from T (none passes), the
    # 2-row frame's (raised from 8) in none
    tb = 4 * sF[0] // 3 + 8
    assert tb - tb // 4 > sF[0]
    gframe(F, gcfg(W, H, (1, 2, 1), thr=8), name="2 rows of cells")
    gframe(blank, gcfg(W, H, (1, 4, 1), thr=tb), name="4 rows of cells, blank")
    gframe(F, gcfg(W, H, (1, 4, 1), thr=tb), name="4 rows of cells, kept key")
    # max(T/8, 1) below 8: raised from 7 twice (9), then a checker whose scores are all 8
    chk8 = pattern(W, H, lambda x, y: 111 if (x // 4 + y // 4) % 2 else 100)
    assert scores(chk8, W, H)[0] == 8
    for j in range(2):
        gframe(binary, gcfg(W, H, one, thr=7), name=f"raised from 7, {j}")
    gframe(chk8, gcfg(W, H, one, thr=7), name="raised to 9: a checker of scores 8")
    # SOFT_RESET after an adaptation (the same key): the next frame starts at THRESHOLD again
    # (T = s + s/8 for F's strongest candidate in the third row of cells: lowered, s passes)
    s2 = next(v for v, x, y in cands(F, W, H) if y >= 32)
    ts = s2 + s2 // 8
    assert ts - ts // 4 < s2 < ts
    gframe(blank, gcfg(W, H, (4, 3, 2), thr=ts), name=f"lowered from {ts}")
    gframe(noise(W, H, 3960), gcfg(W, H, (4, 3, 2), thr=ts), at=(1500, EN | IRQ_EN | SOFT),
           name=f"soft reset at 1500 after a lowering from {ts}")
    gframe(F, gcfg(W, H, (4, 3, 2), thr=ts), name=f"after it: {ts} again")
    # columns 8..15 under output stalls (a record waits in S_E_OUT)
    for g, st in (((16, 4, 4), (0, 90)), ((12, 6, 3), (0, 80))):
        gframe(noise(W, H, 3970 + g[0]), gcfg(W, H, g), stall=st, name=f"grid {g} under stalls {st}")

    # the commands frame() has no form for (harness.cpp): three or more transfers back to back
    # (`then` again), more than one `set`, a hardware reset mid-frame (`reset BEATS N`: the
    # command ends there); the registers read after it as after() reads them
    nch = [0]

    def gchain(parts, c, stall, seed, sets=(), reset=None, at=None):
        nch[0] += 1
        files = [f"g{nch[0]:02d}_{j}.bin" for j in range(len(parts))]
        for fn, pix in zip(files, parts):
            open(os.path.join(a.out, "frames", fn), "wb").write(bytes(pix))
        L(f"stall {stall[0]} {stall[1]} {seed}")
        L(f"taps {c['w'] & 0xFFFF} {c['h'] & 0xFFFF}")
        rd("FRAMES")
        L(f"frame frames/{files[0]}" + (f" at {at[0]} {R['REG_CONTROL']:x} {at[1]:x}" if at else "")
          + "".join(f" set {b} {R['REG_' + n]:x} {v:x}" for b, n, v in sets)
          + (f" reset {reset[0]} {reset[1]}" + (f" delay {reset[2]}" if len(reset) > 2 else "") if reset else "")
          + "".join(f" then frames/{f}" for f in files[1:]))
        for n in ("STATUS", "FRAMES", "CORNERS", "DETECTED", "CYCLES", "SIZE_ERRORS"):
            rd(n)
        L("irq")
        wr("STATUS", 1 << R["STATUS_DONE_LSB"])
        rd("STATUS")
        L("irq")

    # four end-of-frame records of earlier frames in the FIFO when a grid frame starts (`lead`
    # 4; its count down and the bypass's hold): a 64x48 frame without the grid whose records
    # keep the output (99% stalled) busy, then three BAD frames (K 16384, written at its beat
    # 100 with GRID; their records are pushed at once, FIFO room or not) of 1, 1 and 60 bytes,
    # K written back at the third's beat 10, then the grid frame; then a grid frame behind
    gchain([noise(W, H, 3720), [5], [6], noise(60, 1, 7), noise(W, H, 3721)], gcfg(W, H, (0, 0, 0)), (0, 99), 1,
           sets=((100, "K", 16384), (100, "GRID", greg(1, 1, 1)), (W * H + 2 + 10, "K", K0)))
    gframe(noise(W, H, 3722), gcfg(W, H, (1, 1, 1)), name="a grid frame behind four lead records")
    # a hardware reset in a grid frame (the band's columns hold records), then a grid frame: the
    # reset's clear empties every column
    for j, beat in enumerate((1000, 1500, 2200)):
        gchain([noise(W, H, 3980 + j)], gcfg(W, H, (4, 3, 2)), (0, 0), 1, reset=(beat, 4))
        gframe(noise(W, H, 3990 + j), gcfg(W, H, (4, 3, 2)), name=f"after a hardware reset at beat {beat}")
    # a one-cycle hardware reset in the cycle an ABORTED grid frame's end-of-frame record is
    # taken (SOFT_RESET without ENABLE at beat 1500, the reset 10 cycles after it, found by a
    # scan): the thresholds' key must not be loaded (the reset restarts them); then a 16x16 frame
    # at THRESHOLD 0 with the reset's latched settings (16x16, THRESHOLD 0) and this grid, whose
    # one candidate (15,773) passes THRESHOLD 0 and not the adapted cell (lowered from ts)
    gframe(blank, gcfg(W, H, (4, 3, 2), thr=ts), name=f"lowered from {ts}, for the reset")
    gchain([noise(W, H, 3960)], gcfg(W, H, (4, 3, 2), thr=ts), (0, 0), 1, at=(1500, SOFT), reset=(1500, 1, 10))
    chk16 = pattern(16, 16, lambda x, y: 150 if (x // 4 + y // 4) % 2 else 77)
    assert 0 < scores(chk16, 16, 16)[0] < ts - ts // 4
    gframe(chk16, gcfg(16, 16, (4, 3, 2)), name="16x16 after a 1-cycle reset")
    for n in ("STATUS", "FRAMES", "CORNERS", "DETECTED", "GRID", "CAPS"):
        rd(n)

    # (appended after the redrawn grid sweep of hw/build/mutants-grid.json, on the RTL with
    # keys_now cleared by a reset: its survivors)
    # a kept key whose fields have the bits a held key's mutant flips on (COLS 2: bit 1; K 8:
    # bit 3; HEIGHT 44: bit 2), the frames behind it 0..3 idle cycles later (either parity of
    # the cycles since the key was loaded); T0 lowered once passes the photo's strongest
    pk = photo(jF, W, 44)
    sk = scores(pk, W, 44)[0]
    tk = next(t for t in range(sk, 2 * sk) if t - t // 4 == sk - 1)
    gframe(blank[:W * 44], gcfg(W, 44, (2, 1, 8), thr=tk), name=f"kept key 64x44 (2, 1, 8) from {tk}")
    for j in range(4):
        L(f"idle {j}")
        gframe(pk, gcfg(W, 44, (2, 1, 8), thr=tk), name=f"kept key 64x44 (2, 1, 8), {j} idle")
    gframe(blank, gcfg(W, H, (2, 2, 2), thr=tk), name="a new key")
    # a band's first candidate behind bands sent out (next_cand: cell_y = cand_y): 8 rows of
    # 6 px, one column, K 1; the frame before raises row 4 (y 24..29: binary noise) and lowers
    # row 0 (no candidate: y < 6); then a square whose top-left corner is band 4's first
    # candidate, its score s4 = T: it fails row 4's T + T/8 and passes row 0's 0.5625 T
    sq = pattern(W, H, lambda x, y: 130 if 30 <= x < 44 and 25 <= y < 40 else 40)
    c4 = sorted((y, x, v) for v, x, y in cands(sq, W, H) if 24 <= y < 30)
    t4 = c4[0][2]
    nz = pattern(W, H, lambda x, y: 255 * (random.Random(x * 977 + y).random() < 0.5) if 22 <= y < 32 else 90)
    assert sum(v > t4 for v, x, y in cands(nz, W, H) if 24 <= y < 30) > 4, "gen.py: too few row-4 corners"
    gframe(nz, gcfg(W, H, (1, 8, 1), thr=t4), name=f"row 4 raised from {t4}")
    gframe(sq, gcfg(W, H, (1, 8, 1), thr=t4), name=f"band 4's first candidate {c4[0]}")
    gframe(blank, gcfg(W, H, (2, 2, 2), thr=t4), name="a new key")
    # strong corners (a 0/255 checker of 8-pixel squares): scores >= 2^21, kept and sent
    big = pattern(W, H, lambda x, y: 255 if (x // 8 + y // 8) % 2 else 0)
    sb = scores(big, W, H)
    assert any(v >> 21 & 1 for v in sb[:8])
    gframe(big, gcfg(W, H, (4, 3, 2)), name="grid checker of 8-pixel squares")
    # thresholds with bit 25 set: THRESHOLD 48,000,000 lowered once (36,000,000: bit 25 set,
    # its next lowering's 27,000,000 clear), then the 8-pixel checker, the same key: no score
    # passes (every score < 2^25; the checker's > 36,000,000 - 2^25)
    t25 = 48000000
    assert (t25 - t25 // 4) >> 25 & 1 and sb[0] > (t25 - t25 // 4) - (1 << 25)
    gframe(blank, gcfg(W, H, (2, 2, 2), thr=t25), name=f"lowered from {t25}")
    gframe(big, gcfg(W, H, (2, 2, 2), thr=t25), name=f"the checker at {t25 - t25 // 4}")
    gframe(big, gcfg(W, H, (2, 2, 2), thr=t25), name=f"the checker at {t25 - t25 // 4} lowered")
    gframe(blank, gcfg(W, H, (3, 3, 2), thr=t25), name="a new key")
    # the cap 4·THRESHOLD at bits the ceiling's mutants flip (THRESHOLD's bit 1 set, bits 4, 8,
    # 13 clear), a candidate of F at 4T + 1 or 4T + 2; and a lowering to a candidate's score
    # with bit 5 set (it does not pass; 32 below it, it would)
    aF = [v for v, x, y in cands(F, W, H)]
    tc = [t for v in aF for t in ((v - 1) // 4, (v - 2) // 4)
          if 4 * t < v <= 4 * t + 2 and t >> 1 & 1 and not (t >> 4 & 1 or t >> 8 & 1 or t >> 13 & 1)
          and sum(u > 4 * t for u in nb) > 4]
    for t in tc[:1]:
        seq(f"capped at 4x{t} (bits 1, 4, 8, 13)", t, binary, 13)
    v5 = [v for v in aF if v >> 5 & 1]
    for v in v5[:1]:
        t = next(t for t in range(v, 2 * v + 2) if t - t // 4 == v)
        seq(f"lowered from {t} to {v} (bit 5)", t, blank)
    # one slot (K 1), the scan's minimum of equal odd scores with bit 2 clear: weak corners
    # first (a low-contrast checker above row 16), then a 4-pixel checker's first row of
    # corners, equal scores (the strongest: the first of them replaces the weak one and stays)
    def k1(cs, f=lambda v: v):
        kept, mn = None, None
        for y, x, v in sorted((y, x, v) for v, x, y in cs):
            if kept is None or v > mn:
                kept, mn = (x, y), (v if kept is None else f(v))
        return kept
    for hi in range(216, 240):
        tw = pattern(W, H, lambda x, y: (hi if (x // 4 + y // 4) % 2 else 30) if y >= 16
                     else (111 if (x // 4 + y // 4) % 2 else 100))
        ct = cands(tw, W, H)
        if k1(ct) != k1(ct, lambda v: v ^ 1 if not v & 4 else v):
            gframe(tw, gcfg(W, H, one), name=f"one slot: weak corners above row 16, then equal odd scores ({hi})")
            break
    # a grid frame, then (back to back) a BAD frame of one byte (K 16384, written at the first's
    # beat W·H - 300): its end-of-frame record is pushed as soon as it starts, just after the
    # grid unit's clear ends
    gframe(noise(W, H, 4000), gcfg(W, H, (4, 3, 2)), setreg=(W * H - 300, "K", 16384), then=[5],
           name="a grid frame, then a BAD frame of one byte")
    gframe(noise(W, H, 4001), gcfg(W, H, (4, 3, 2)), name="after the BAD frame")
    # a grid frame started within the clear after a hardware reset (WIDTH, HEIGHT, GRID and
    # CONTROL written right behind it; THRESHOLD at its reset value): it waits for the clear,
    # then keeps one of its many candidates (K 1)
    for j, n in enumerate((1, 2, 4)):
        fn = f"gr{j}.bin"
        open(os.path.join(a.out, "frames", fn), "wb").write(bytes(noise(W, H, 4100 + j)))
        L("stall 0 0 1")
        L(f"taps {W} {H}")
        L(f"reset {n}")
        wr("WIDTH", W)
        wr("HEIGHT", H)
        wr("GRID", greg(1, 1, 1))
        wr("CONTROL", EN | IRQ_EN)
        L(f"frame frames/{fn}")
        for r in ("STATUS", "FRAMES", "CORNERS", "DETECTED", "CYCLES", "SIZE_ERRORS"):
            rd(r)
        L("irq")
        wr("STATUS", 1 << R["STATUS_DONE_LSB"])
        rd("STATUS")
        L("irq")
        gframe(chk16, gcfg(16, 16, (2, 2, 1)), name=f"after a grid frame in the clear after a reset of {n}")
    for n in ("STATUS", "FRAMES", "CORNERS", "DETECTED", "GRID", "CAPS"):
        rd(n)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("cmd", choices=["script", "check", "candidates"])
    p.add_argument("--rtl"); p.add_argument("--expect"); p.add_argument("--images")
    p.add_argument("--out", required=True); p.add_argument("--log")
    p.add_argument("--family", choices=["hunt", "hunt2", "hunt3"], default="hunt")
    p.add_argument("--first", type=int, default=0); p.add_argument("--count", type=int, default=100)
    p.add_argument("--grid", action="store_true", help="script: the grid's frames too (the GRID = 1 build)")
    a = p.parse_args()
    if a.grid:
        global MAX_W, MAX_H
        MAX_W, MAX_H = GRID_MAX_W, GRID_MAX_H
    if a.cmd != "candidates" and not a.expect:
        p.error("--expect is required")
    {"script": script, "check": check, "candidates": candidates}[a.cmd](a)


if __name__ == "__main__":
    main()
