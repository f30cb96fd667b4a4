#!/usr/bin/env python3
"""Helpers of hw/synth/area.sh (standard library only).

  area.py taps N [TW]        the constant taps of the area runs: a sampled Gaussian,
                             sigma = R/2 (every tap non-zero), scaled to TW-bit signed,
                             as a Verilog literal for conv_factored's U and V
  area.py merge ROWS SKIPPED OUT
                             replaces OUT's rows of the same (design, n, coeffs) as a row
                             of ROWS or SKIPPED (a partial run: area.sh --core, --nms,
                             --conv, --shipped) by ROWS', then writes area_fit.json and
                             area.svg from the merged rows and prints the tables
  area.py core|nms ROWS SKIPPED OUT
                             the same (the names of earlier versions)
  area.py report ROWS SKIPPED OUT [--quick]
                             ROWS: one JSON row a line (area.sh); writes OUT (area.json,
                             a list of rows), OUT's area_fit.json (log-log growth
                             exponents) and area.svg; prints Markdown tables; --quick
                             asserts the ordering of the counts instead of fitting
"""
import json
import math
import os
import sys


def taps(n, tw=12):
    r = (n - 1) // 2
    top = (1 << (tw - 1)) - 1
    vals = [round(top * math.exp(-2.0 * (j - r) ** 2 / r**2)) for j in range(n)]
    word = 0
    for j, v in enumerate(vals):  # tap j at [j*TW +: TW]
        word |= (v & ((1 << tw) - 1)) << (j * tw)
    return f"{n * tw}'h{word:x}"


RES = ["lut", "ff", "dsp", "bram18", "bram36"]
# the units of Vivado's utilisation report: slice_lut = lut (LUT1-6) + srl + the LUTs of
# lutram (hw/synth/synth.sh); in area.json beside RES (null in rows from before they were kept)
VIVADO = ["srl", "lutram", "slice_lut"]
KEEP = ["design", "n", "coeffs"] + RES + VIVADO
# the shipped modules (hw/rtl): rows beside the reference designs, not fitted against N
SHIPPED = {"harris_core", "harris_deriv", "harris_smooth", "harris_nms"}
# (factored, naive, coeffs, resources, sizes) where the paper's tables have factored <
# naive and ours must too; --quick asserts them (the paper: conv LUT 7.7x, FF 3.2x, DSP
# 1.7x at 5x5; NMS LUT 1.8x, FF 1.2x at 7x7). The DSP count of conv_naive folded by the
# Gaussian's symmetry is ceil(N/2)^2 against the factored form's 2N: 9 < 10 at N = 5, so
# the factored form wins on DSP from N = 7 only (16 against 14).
ORDER = [
    ("conv_factored", "conv_naive", "constant", ["slice_lut", "ff"], [5, 7]),
    ("conv_factored", "conv_naive", "constant", ["dsp"], [7]),
    ("conv_factored", "conv_naive", "programmable", ["slice_lut", "ff"], [5, 7]),
    ("conv_factored", "conv_naive", "programmable", ["dsp"], [7]),
    ("nms_factored", "nms_naive", None, ["slice_lut", "ff"], [7]),
    ("nms_logarithmic", "nms_naive", None, ["slice_lut", "ff"], [7]),
]


def load(path):
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def fit(points):
    """Least-squares slope of log(y) against log(n); None with fewer than 2 points > 0."""
    pts = [(math.log(n), math.log(y)) for n, y in points if y > 0]
    if len(pts) < 2:
        return None
    mx = sum(p[0] for p in pts) / len(pts)
    my = sum(p[1] for p in pts) / len(pts)
    sxx = sum((p[0] - mx) ** 2 for p in pts)
    return round(sum((p[0] - mx) * (p[1] - my) for p in pts) / sxx, 3)


def series(rows):
    out = {}
    for r in rows:
        if r["n"] is None or r["design"] in SHIPPED:
            continue
        out.setdefault((r["design"], r["coeffs"]), []).append(r)
    return {k: sorted(v, key=lambda r: r["n"]) for k, v in out.items()}


def svg(ser, path):
    """Log-log plot of LUT and DSP against N, one line per design and taps."""
    w, h, m = 900, 420, 60
    pw = (w - 3 * m) / 2
    colours = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#17becf"]
    ns = sorted({r["n"] for v in ser.values() for r in v})
    if not ns:
        return
    lo_n, hi_n = math.log(min(ns)), math.log(max(ns))
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" '
             'font-family="sans-serif" font-size="11">',
             f'<rect width="{w}" height="{h}" fill="white"/>']
    for pi, res in enumerate(["lut", "dsp"]):
        x0 = m + pi * (pw + m)
        ys = [r[res] for v in ser.values() for r in v if r[res] > 0]
        if not ys:
            continue
        lo_y, hi_y = math.floor(math.log10(min(ys))), math.ceil(math.log10(max(ys)))
        hi_y = max(hi_y, lo_y + 1)

        def px(n):
            return x0 + (math.log(n) - lo_n) / max(hi_n - lo_n, 1e-9) * pw

        def py(y):
            return h - m - (math.log10(y) - lo_y) / (hi_y - lo_y) * (h - 2 * m)

        parts.append(f'<rect x="{x0}" y="{m}" width="{pw}" height="{h - 2 * m}" '
                     'fill="none" stroke="#888"/>')
        parts.append(f'<text x="{x0 + pw / 2}" y="{m - 12}" text-anchor="middle" '
                     f'font-size="13">{res.upper()} against N (log-log)</text>')
        for e in range(lo_y, hi_y + 1):
            parts.append(f'<text x="{x0 - 6}" y="{py(10 ** e) + 4}" text-anchor="end">'
                         f'{10 ** e:g}</text>')
        for n in ns:
            parts.append(f'<text x="{px(n)}" y="{h - m + 16}" text-anchor="middle">{n}</text>')
        for ci, ((d, c), v) in enumerate(sorted(ser.items(), key=lambda kv: str(kv[0]))):
            pts = [(px(r["n"]), py(r[res])) for r in v if r[res] > 0]
            if len(pts) < 1:
                continue
            col = colours[ci % len(colours)]
            dash = ' stroke-dasharray="5,3"' if c == "programmable" else ""
            parts.append(f'<polyline fill="none" stroke="{col}" stroke-width="2"{dash} points="'
                         + " ".join(f"{x:.1f},{y:.1f}" for x, y in pts) + '"/>')
            if pi == 0:
                label = d + (f" ({c})" if c else "")
                parts.append(f'<text x="{x0 + 8}" y="{m + 16 + 14 * ci}" fill="{col}">{label}</text>')
    parts.append("</svg>")
    with open(path, "w") as f:
        f.write("\n".join(parts) + "\n")


def key(r):
    n = r["n"]
    n = None if n in (None, "-") else int(n)
    c = None if r["coeffs"] in (None, "-") else r["coeffs"]
    return (r["design"], n, c)


def report(rows_path, skipped_path, out, quick, merge=False):
    rows = load(rows_path)
    skipped = load(skipped_path)
    if merge:  # the committed rows of the other designs, the new ones in their places
        if not rows:
            sys.exit(f"area: no row synthesised, {out} left as it was")
        new = {key(r): r for r in rows}
        gone = {key(s_) for s_ in skipped}
        with open(out) as f:
            old = json.load(f)
        merged = [new.pop(key(r), r) for r in old if key(r) not in gone]
        rows = merged + [r for r in rows if key(r) in new]
        fit_path = os.path.join(os.path.dirname(out) or ".", "area_fit.json")
        if os.path.exists(fit_path):
            with open(fit_path) as f:
                skipped = [s_ for s_ in json.load(f).get("skipped", [])
                           if key(s_) not in gone and all(key(s_) != key(r) for r in rows)] + skipped
    with open(out, "w") as f:
        json.dump([{k: r.get(k) for k in KEEP} for r in rows], f, indent=1)
        f.write("\n")
    ser = series(rows)
    base = os.path.dirname(out) or "."
    if not quick:
        fits = [{"design": d, "coeffs": c, "n": [r["n"] for r in v],
                 **{res: fit([(r["n"], r[res]) for r in v]) for res in RES},
                 "bram36_eq": fit([(r["n"], r["bram36"] + r["bram18"] / 2) for r in v])}
                for (d, c), v in sorted(ser.items(), key=lambda kv: str(kv[0]))]
        with open(os.path.join(base, "area_fit.json"), "w") as f:
            json.dump({"fit": "least-squares slope of log(count) against log(N), zero counts left out",
                       "exponents": fits, "skipped": skipped}, f, indent=1)
            f.write("\n")
        svg(ser, os.path.join(base, "area.svg"))
    # the tables
    def cell(r, k):
        return "-" if r.get(k) is None else str(r[k])
    print("| design | N | taps | LUT | SRL | LUTRAM | SLICE_LUT | FF | DSP48E1 | RAMB18E1 | RAMB36E1 | s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['design']} | {r['n'] if r['n'] is not None else '-'} | {r['coeffs'] or '-'} "
              + "".join(f"| {cell(r, k)} " for k in ["lut", "srl", "lutram", "slice_lut", "ff", "dsp",
                                                    "bram18", "bram36", "seconds"]) + "|")
    print()
    print("| factored / naive | N | taps | LUT | SLICE_LUT | FF | DSP | BRAM36 eq. |")
    print("|---|---|---|---|---|---|---|---|")
    idx = {(r["design"], r["n"], r["coeffs"]): r for r in rows}

    def ratio(a, b):
        if a is None or b is None:
            return "-"
        return f"{b / a:.2f}x" if a > 0 else ("-" if b == 0 else "inf")
    fails = []
    shown = set()
    for fd, nd, c, res, qns in ORDER:
        for n in sorted({r["n"] for r in rows if r["n"] is not None}):
            f_, n_ = idx.get((fd, n, c)), idx.get((nd, n, c))
            if not f_ or not n_:
                continue
            bf, bn = f_["bram36"] + f_["bram18"] / 2, n_["bram36"] + n_["bram18"] / 2
            if (fd, nd, c, n) not in shown:
                shown.add((fd, nd, c, n))
                print(f"| {fd} / {nd} | {n} | {c or '-'} | {ratio(f_['lut'], n_['lut'])} "
                      f"| {ratio(f_.get('slice_lut'), n_.get('slice_lut'))} "
                      f"| {ratio(f_['ff'], n_['ff'])} | {ratio(f_['dsp'], n_['dsp'])} | {ratio(bf, bn)} |")
            if n in qns:
                fails += [f"{fd} {res_} {f_.get(res_)} >= {nd} {n_.get(res_)} at N={n} ({c or '-'})"
                          for res_ in res
                          if f_.get(res_) is None or n_.get(res_) is None or not f_[res_] < n_[res_]]
    if skipped:
        print()
        for s_ in skipped:
            print(f"skipped: {s_['design']} N={s_['n']} {s_['coeffs']} (over {s_['limit_seconds']} s)")
    if quick:
        missing = [(d, n, c) for fd, nd, c, _, qns in ORDER for n in qns
                   for d in (fd, nd) if (d, n, c) not in idx]
        if missing or skipped:
            fails.append(f"missing results: {missing} {skipped}")
        if fails:
            print("area: FAIL: " + "; ".join(fails), file=sys.stderr)
            sys.exit(1)
        print("area: ordering holds (factored < naive where the paper says so)")


if __name__ == "__main__":
    if sys.argv[1:2] == ["taps"]:
        print(taps(int(sys.argv[2]), int(sys.argv[3]) if len(sys.argv) > 3 else 12))
    elif sys.argv[1:2] in (["merge"], ["core"], ["nms"]) and len(sys.argv) == 5:
        report(sys.argv[2], sys.argv[3], sys.argv[4], False, merge=True)
    elif sys.argv[1:2] == ["report"]:
        report(sys.argv[2], sys.argv[3], sys.argv[4], "--quick" in sys.argv[5:])
    else:
        sys.exit(__doc__)
