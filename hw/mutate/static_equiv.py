#!/usr/bin/env python3
"""hw/mutate: which mutate commands are no-ops by construction (statically equivalent).

  static_equiv.py DESIGN.il LIST.txt   # prints "line-number<TAB>reason" for each no-op mutant

Yosys' modes: inv flips the bit; const0/const1 tie it; cnot0/cnot1 flip it when another bit of
the same port (ctrlbit) is 0/1. A mutant is a no-op when the bit it ties is already that
constant, or when the bit its cnot listens to is a constant that never flips it, or when the bit
it ties is x (undefined: any constant is one of the unmutated netlist's behaviours): read from the
elaborated design's connections (a cell port bit wired to a constant, directly or through module
level connections). Only these; reachable-state arguments (a counter bit never set) stay manual.
"""
import re
import sys


def parse_sig(s, widths):
    """An RTLIL sigspec as a list of bits, LSB first: ('c', '0'/'1'/'x') or ('w', wire, index)."""
    s = s.strip()
    if s.startswith("{"):
        parts = re.findall(r"\d+'[01xz]+|\S+ \[\d+(?::\d+)?\]|\S+", s[1:-1].strip())
        bits = []
        for p in reversed(parts):  # concatenation: MSB first
            bits += parse_sig(p, widths)
        return bits
    if re.fullmatch(r"-?\d+", s):  # a bare integer: 32 bits
        return [("c", str((int(s) >> i) & 1)) for i in range(32)]
    m = re.fullmatch(r"(\d+)'([01xz]+)", s)
    if m:
        v = m.group(2)
        # a short value is extended by its first bit if that is x or z (RTLIL's "2'x"), else by 0
        v = v.rjust(int(m.group(1)), v[0] if v[0] in "xz" else "0")
        return [("c", ch) for ch in reversed(v)]
    m = re.fullmatch(r"(\S+) \[(\d+)(?::(\d+))?\]", s)
    if m:
        hi = int(m.group(2)); lo = int(m.group(3)) if m.group(3) else hi
        return [("w", m.group(1), i) for i in range(lo, hi + 1)]
    return [("w", s, i) for i in range(widths.get(s, 1))]


def main():
    design, listf = sys.argv[1], sys.argv[2]
    widths, cells, conns = {}, {}, []
    cur = None
    for ln in open(design):
        t = ln.split("  #")[0].rstrip()
        m = re.match(r"\s*wire (?:width (\d+) )?(?:(?:input|output|inout) \d+ )?(?:upto |signed |offset -?\d+ )*(\S+)$", t)
        if m:
            widths[m.group(2)] = int(m.group(1) or 1)
            continue
        m = re.match(r"  cell \S+ (\S+)", t)
        if m:
            name = ln.split("# ", 1)[1].strip() if "# " in ln else m.group(1)
            cur = cells.setdefault(name, {})
            continue
        if t.startswith("  end") and not t.startswith("    "):
            cur = None
            continue
        m = re.match(r"    connect \\(\S+) (.+)$", t)
        if m and cur is not None:
            cur[m.group(1)] = m.group(2)
            continue
        m = re.match(r"  connect (.+)$", t)
        if m:
            conns.append(m.group(1))
    # module-level connections: wire bits driven by constants
    const = {}
    for c in conns:
        # split "lhs rhs" at the top level
        depth, cut = 0, None
        for i, ch in enumerate(c):
            depth += ch == "{"; depth -= ch == "}"
            if ch == " " and depth == 0 and i > 0 and not re.match(r" \[", c[i:]):
                cut = i
                break
        if cut is None:
            continue
        lhs, rhs = parse_sig(c[:cut], widths), parse_sig(c[cut:], widths)
        for a, b in zip(lhs, rhs):
            if a[0] == "w" and b[0] == "c":
                const[(a[1], a[2])] = b[1]

    def bit(b):
        if b[0] == "c":
            return b[1]
        return const.get((b[1], b[2]))

    for n, ln in enumerate(open(listf), 1):
        g = lambda o: (re.search(rf" -{o} (\S+)", ln) or [None, None])[1]
        mode, cell, port = g("mode"), g("cell"), g("port")
        if cell not in cells or port not in cells[cell]:
            continue
        bits = parse_sig(cells[cell][port], widths)
        pb = int(g("portbit"))
        cb = int(g("ctrlbit")) if g("ctrlbit") else pb
        if max(pb, cb) >= len(bits):
            continue  # a sigspec this parser does not take apart (e.g. 2'x): no claim
        if mode in ("const0", "const1") and bit(bits[pb]) == mode[-1]:
            print(f"{n}\tstatic: {port}[{pb}] of this cell is the constant {mode[-1]} already")
        elif mode in ("const0", "const1") and bit(bits[pb]) == "x":
            # Yosys' proc writes x where a branch leaves an intermediate signal undefined: the
            # unmutated netlist may take any value there, so tying it is one of its own behaviours
            print(f"{n}\tstatic: {port}[{pb}] of this cell is x (undefined in the netlist), "
                  f"so tying it to {mode[-1]} refines it: no behaviour the unmutated core lacks")
        if mode in ("cnot0", "cnot1"):
            v = bit(bits[cb])
            if v is not None and v != mode[-1] and v in "01":
                print(f"{n}\tstatic: {mode} flips {port}[{pb}] when {port}[{cb}] is {mode[-1]}; "
                      f"{port}[{cb}] is the constant {v}")


if __name__ == "__main__":
    main()
