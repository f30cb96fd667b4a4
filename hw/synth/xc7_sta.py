#!/usr/bin/env python3
"""Static timing of a flattened Yosys `synth_xilinx` netlist (Zynq-7000 / 7-series, speed -1).

    yosys -p "read_verilog ...; synth_xilinx -family xc7 -flatten -top TOP; write_json net.json"
    xc7_sta.py net.json TOP [--period 6.0] [--paths 5] [--fanout 10] [--no-fail]

Every register-to-register path (flip-flops, SRLs, LUT RAM, block RAM, DSP48E1 registers) is
timed, and so are the paths from and to the top's ports: the core sits behind AXI register
slices (bitstreams/build_bd.tcl), so an input port is taken as a slice's flip-flop output
(clock-to-Q, then a routed net) and an output port as a net into a slice's flip-flop through one
LUT (the slice's ready/valid logic) and its setup. Exit status 1 when the worst path exceeds
--max-path (default: the period minus the clock uncertainty), unless --no-fail.

The delay model is pessimistic on purpose (a margin against Vivado, not a best guess), so that
anyone can check a figure by hand:
- Cell delays inside LUTs, carry chains, MUXFs, SRLs, LUT RAM, block RAM and DSP48E1s are the
  ones Yosys' own xc7 cell library carries (techlibs/xilinx/cells_sim.v, `specify` blocks and
  DSP48E1 `required`/`arrival` functions), taken from prjxray-db's Artix-7 speed -1 timings:
  the Zynq-7000 -1 fabric (Z-7010/7020 are Artix-7 fabric). Values in picoseconds.
- Flip-flop timing is Vivado's usual report figure for a -1 part, not cells_sim.v's (which is
  faster): clock-to-Q 0.45 ns, CE setup 0.20 ns, synchronous set/reset setup 0.52 ns (the top of
  the 0.43-0.52 ns Vivado reports).
- LUT inputs are assigned to pins the way the router does (pin swapping): the latest input gets
  the fastest pin (I5, 127 ps), the next I4 (238 ps), and so on.
- Routing, which Yosys does not model: every net from one cell to another costs
  NET_BASE + NET_FANOUT * log2(fanout): 0.60 ns for one load (Vivado's 0.5-0.8 ns a level in a
  full device), 1.80 ns for 256 loads. A net of more than MAX_FANOUT (500) loads is costed as an
  unreplicated high-fanout net really routes, 3.5 ns at 500 loads rising to 6.0 ns at 8,000
  (HIGH_FANOUT_*): the design has to replicate such a net itself to meet timing. Free: the
  dedicated wires that need no general routing: the carry chain (CO -> CI), LUT outputs into
  MUXF7/MUXF8, DSP cascades (PCOUT -> PCIN, ACOUT/BCOUT) and a LUT, MUXF or CARRY4 output whose
  only load is the flip-flop or carry input of its own slice. A register whose net has a
  max_fanout attribute is costed as Vivado synthesis builds it: replicated, each copy driving at
  most max_fanout loads (its D net gains one load a copy).
  Placement is unknown, so this is an estimate, not a sign-off: Vivado's timing report on a
  built design is the authority.
- Clock: the period minus CLOCK_UNCERTAINTY (jitter and skew of a PS FCLK on a global buffer).
"""
import argparse
import collections
import json
import math
import re
import sys

NET_BASE = 0.60          # ns, one load, a hop in a full device
NET_FANOUT = 0.15        # ns per doubling of the load count
MAX_FANOUT = 500         # loads; above, an unreplicated high-fanout net:
HIGH_FANOUT_BASE = 3.5   # ns at MAX_FANOUT loads,
HIGH_FANOUT_TOP = 6.0    # ns at HIGH_FANOUT_AT loads (log-interpolated, and beyond)
HIGH_FANOUT_AT = 8000
CLOCK_UNCERTAINTY = 0.15  # ns

# cells_sim.v, in ps
LUT_PINS = [127, 238, 407, 472, 631, 642]          # LUT6 I5..I0 => O, fastest first
MUXF7 = {'I0': 217, 'I1': 223, 'S': 296}
MUXF8 = {'I0': 104, 'I1': 94, 'S': 273}
CARRY4 = {  # (input pin, output pin) => ps
    ('CYINIT', 'O0'): 482, ('S0', 'O0'): 223, ('CI', 'O0'): 222,
    ('CYINIT', 'O1'): 598, ('DI0', 'O1'): 407, ('S0', 'O1'): 400, ('S1', 'O1'): 205, ('CI', 'O1'): 334,
    ('CYINIT', 'O2'): 584, ('DI0', 'O2'): 556, ('DI1', 'O2'): 537, ('S0', 'O2'): 523, ('S1', 'O2'): 558,
    ('S2', 'O2'): 226, ('CI', 'O2'): 239,
    ('CYINIT', 'O3'): 642, ('DI0', 'O3'): 615, ('DI1', 'O3'): 596, ('DI2', 'O3'): 438, ('S0', 'O3'): 582,
    ('S1', 'O3'): 618, ('S2', 'O3'): 330, ('S3', 'O3'): 227, ('CI', 'O3'): 313,
    ('CYINIT', 'CO0'): 536, ('DI0', 'CO0'): 379, ('S0', 'CO0'): 340, ('CI', 'CO0'): 271,
    ('CYINIT', 'CO1'): 494, ('DI0', 'CO1'): 465, ('DI1', 'CO1'): 445, ('S0', 'CO1'): 433, ('S1', 'CO1'): 469,
    ('CI', 'CO1'): 157,
    ('CYINIT', 'CO2'): 592, ('DI0', 'CO2'): 540, ('DI1', 'CO2'): 520, ('DI2', 'CO2'): 356, ('S0', 'CO2'): 512,
    ('S1', 'CO2'): 548, ('S2', 'CO2'): 292, ('CI', 'CO2'): 228,
    ('CYINIT', 'CO3'): 580, ('DI0', 'CO3'): 526, ('DI1', 'CO3'): 507, ('DI2', 'CO3'): 398, ('DI3', 'CO3'): 385,
    ('S0', 'CO3'): 508, ('S1', 'CO3'): 528, ('S2', 'CO3'): 378, ('S3', 'CO3'): 380, ('CI', 'CO3'): 114,
}
FF = {'CQ': 450, 'D': 0, 'CE': 200, 'SR': 520}      # Vivado's -1 figures; SR: R, S, CLR, PRE
SRL = {'CQ': 1472, 'CQ31': 1114, 'D': 173, 'CE': 109}
LUTRAM = {'CQ': 1188, 'DI': 461, 'WE': 654, 'ADDRD': 245}
BRAM = {'CQ': 2454, 'CQ_REG': 882, 'ADDR': 566, 'WE': 532, 'DI': 737, 'REGCE': 360, 'RSTREG': 342}
DSP_CTRL_SETUP = 324   # CE*/RST*/OPMODE/ALUMODE/CARRYIN: not in cells_sim.v; B's register setup

DEDICATED_IN = {('CARRY4', 'CI'), ('MUXF7', 'I0'), ('MUXF7', 'I1'), ('MUXF8', 'I0'),
                ('MUXF8', 'I1'), ('DSP48E1', 'PCIN'), ('DSP48E1', 'ACIN'),
                ('DSP48E1', 'BCIN'), ('DSP48E1', 'CARRYCASCIN'), ('DSP48E1', 'MULTSIGNIN')}
CLOCK_PINS = {'C', 'CLK', 'WCLK', 'CLKARDCLK', 'CLKBWRCLK'}   # global clock buffers: no fanout cost
SLICE_LOCAL_IN = {('FD', 'D'), ('CARRY4', 'S'), ('CARRY4', 'DI')}
# A top port meets an AXI register slice's flip-flop: an input launches at its clock-to-Q, an
# output ends at its setup behind one LUT of the slice's handshake logic (slowest pin; the
# LUT-to-FF hop inside the slice is free, FF D setup 0).
PORT_OUT_SETUP = LUT_PINS[-1]   # ps


def param(cell, name, default=0):
    v = cell['parameters'].get(name, default)
    if isinstance(v, str):
        try:
            return int(v, 2)
        except ValueError:
            return v.strip()
    return v


def dsp_timing(c):
    """DSP48E1 pin timing in ps: (A/B/C/D setup, P arrival) per cells_sim.v's functions."""
    areg, breg, creg = param(c, 'AREG', 1), param(c, 'BREG', 1), param(c, 'CREG', 1)
    mreg, preg, dreg, adreg = (param(c, 'MREG', 1), param(c, 'PREG', 1),
                               param(c, 'DREG', 1), param(c, 'ADREG', 1))
    mult = param(c, 'USE_MULT', 'MULTIPLY') != 'NONE'
    dport = param(c, 'USE_DPORT', 'FALSE') == 'TRUE'
    patdet = param(c, 'USE_PATTERN_DETECT', 'NO_PATDET') != 'NO_PATDET'
    req = {}
    # A
    if areg:
        req['A'] = 254
    elif mult and not dport:
        req['A'] = 1416 if mreg else (3030 if patdet else 2739) if preg else None
    elif mult and dport:
        req['A'] = 2400 if mreg else 1283 if adreg else (4014 if patdet else 3723) if preg else None
    else:
        req['A'] = (1730 if patdet else 1441) if preg else None
    # B
    if breg:
        req['B'] = 324
    elif mreg:
        req['B'] = 1285
    elif mult:
        req['B'] = (2898 if patdet else 2608) if preg else None
    else:
        req['B'] = (1718 if patdet else 1428) if preg else None
    req['C'] = 168 if creg else (1534 if patdet else 1244) if preg else None
    req['D'] = (248 if dreg else 1195 if adreg else 2310 if mreg else 3635 if preg else None) \
        if (mult and dport) else None
    req['PCIN'] = (1315 if patdet else 1025) if preg else None
    # P (and PCOUT, +0.1 ns): clock to out through the last register
    if preg:
        arr = 329
    elif creg or mreg:
        arr = 1687 if creg else 1671
    elif dport:
        arr = 3935 if areg else 3908 if dreg else 2958 if adreg else 2813 if breg else None
    elif mult:
        arr = 2952 if areg else 2813 if breg else None
    else:
        arr = 1687 if creg else 1632 if areg else 1616 if breg else None
    return req, arr


# A DSP48E1 with no register on a path is combinational from pin to P; cells_sim.v gives the
# register-to-pin figures only, so a fully combinational multiply is taken as the A-pin setup
# to PREG (2739 ps) plus P's clock-to-out (329): the same pin-to-pin time.
DSP_COMB_AB_TO_P = 2739 + 329 - 254
DSP_COMB_C_TO_P = 1244 + 329 - 168


def net_delay(fanout):
    if fanout > MAX_FANOUT:
        span = math.log2(HIGH_FANOUT_AT / MAX_FANOUT)
        return HIGH_FANOUT_BASE + (HIGH_FANOUT_TOP - HIGH_FANOUT_BASE) * min(
            1.0, math.log2(fanout / MAX_FANOUT) / span)
    return NET_BASE + NET_FANOUT * math.log2(max(fanout, 1))


class Netlist:
    def __init__(self, mod):
        self.cells = mod['cells']
        self.netname = {}
        for nn, n in mod['netnames'].items():
            for i, b in enumerate(n['bits']):
                if isinstance(b, int) and (b not in self.netname or self.netname[b].startswith('$')):
                    self.netname[b] = f"{nn}[{i}]" if len(n['bits']) > 1 else nn
        self.loads = collections.defaultdict(list)   # bit -> [(cell, kind, pin)]
        self.driver = {}                             # bit -> (cell, kind, pin)
        for cn, c in self.cells.items():
            dirs = c.get('port_directions', {})
            for pn, bits in c['connections'].items():
                for i, b in enumerate(bits):
                    if not isinstance(b, int):
                        continue
                    if dirs.get(pn) == 'input' and pn not in CLOCK_PINS:
                        self.loads[b].append((cn, pn, i))
                    elif dirs.get(pn) == 'output':
                        self.driver[b] = (cn, pn, i)
        # the top's ports, as pseudo-cells 'port:NAME' (the register slice's flip-flop)
        self.ports = {}   # pseudo-cell -> direction
        for pn, p in mod.get('ports', {}).items():
            pc = f'port:{pn}'
            self.ports[pc] = p['direction']
            for i, b in enumerate(p['bits']):
                if not isinstance(b, int):
                    continue
                if p['direction'] == 'output':
                    self.loads[b].append((pc, 'D', i))
                elif p['direction'] == 'input':
                    self.driver[b] = (pc, 'Q', i)
        # a flip-flop whose net carries max_fanout (Vivado synthesis replicates the register
        # until no copy drives more): each copy's net has at most that many loads, and the
        # register's D net one load per copy
        self.fanout = {b: len(v) for b, v in self.loads.items()}
        for nn, n in mod['netnames'].items():
            mf = param({'parameters': n.get('attributes', {})}, 'max_fanout', 0)
            if not isinstance(mf, int) or mf <= 0:
                continue
            for b in n['bits']:
                drv = self.driver.get(b)
                if not isinstance(b, int) or not drv or self.kind(drv[0]) != 'FD':
                    continue
                copies = -(-len(self.loads[b]) // mf)
                self.fanout[b] = min(len(self.loads[b]), mf)
                for d in bits_of(self.cells[drv[0]], 'D'):
                    self.fanout[d] = self.fanout.get(d, 0) + copies - 1

    def kind(self, cn):
        if cn in self.ports:
            return 'PORT'
        t = self.cells[cn]['type']
        return 'FD' if t in ('FDRE', 'FDSE', 'FDCE', 'FDPE') else t

    def type(self, cn):
        return self.cells[cn]['type'] if cn in self.cells else 'PORT'

    def wire(self, b, sink_cell, sink_pin):
        """Routing delay of bit b into one sink pin, in ns."""
        sk = self.kind(sink_cell)
        if (sk, sink_pin) in DEDICATED_IN:
            return 0.0
        fo = self.fanout.get(b, 0)
        drv = self.driver.get(b)
        if fo == 1 and drv and (sk, sink_pin) in SLICE_LOCAL_IN:
            dk = self.kind(drv[0])
            if dk.startswith('LUT') or dk in ('CARRY4', 'MUXF7', 'MUXF8'):
                return 0.0
        return net_delay(fo)


def bits_of(c, pn):
    return [b for b in c['connections'].get(pn, []) if isinstance(b, int)]


def analyse(net):
    """Returns (arrival per bit, predecessor per bit, endpoints [(required bit, setup ns, cell, pin)])."""
    cells = net.cells
    launch = {}                              # bit -> (clock-to-out ns, cell)
    arcs = collections.defaultdict(list)     # out bit -> [(in bit, pin, cell delay ns or 'lut')]
    ends = []                                # (bit, setup ns, cell, pin)

    def setup(c, cn, pins, ps):
        for pn in pins:
            for b in bits_of(c, pn):
                ends.append((b, ps / 1000.0, cn, pn))

    for cn, c in cells.items():
        t = c['type']
        conn = c['connections']
        if t.startswith('LUT') and t[3:].isdigit():
            o = bits_of(c, 'O')[0]
            arcs[o] = [(b, pn, 'lut') for pn in conn if pn.startswith('I') for b in bits_of(c, pn)]
        elif t in ('MUXF7', 'MUXF8'):
            tab = MUXF7 if t == 'MUXF7' else MUXF8
            o = bits_of(c, 'O')[0]
            arcs[o] = [(b, pn, tab[pn] / 1000.0) for pn in ('I0', 'I1', 'S') for b in bits_of(c, pn)]
        elif t == 'CARRY4':
            for opn in ('O', 'CO'):
                for j, o in enumerate(conn.get(opn, [])):
                    if not isinstance(o, int):
                        continue
                    for ipn in ('CI', 'CYINIT', 'S', 'DI'):
                        for i, b in enumerate(conn.get(ipn, [])):
                            key = (ipn if ipn in ('CI', 'CYINIT') else f'{ipn}{i}', f'{opn}{j}')
                            if isinstance(b, int) and key in CARRY4:
                                arcs[o].append((b, ipn, CARRY4[key] / 1000.0))
        elif t in ('INV',):
            o = bits_of(c, 'O')[0]
            arcs[o] = [(b, 'I', 0.127) for b in bits_of(c, 'I')]
        elif t in ('FDRE', 'FDSE', 'FDCE', 'FDPE'):
            for o in bits_of(c, 'Q'):
                launch[o] = (FF['CQ'] / 1000.0, cn)
            setup(c, cn, ['D'], FF['D'])
            setup(c, cn, ['CE'], FF['CE'])
            setup(c, cn, ['R', 'S', 'CLR', 'PRE'], FF['SR'])
        elif t in ('SRL16E', 'SRLC32E'):
            addr = [pn for pn in conn if pn.startswith('A')]
            for o in bits_of(c, 'Q'):
                launch[o] = (SRL['CQ'] / 1000.0, cn)
                arcs[o] = [(b, pn, 'lut') for pn in addr for b in bits_of(c, pn)]
            for o in bits_of(c, 'Q31'):
                launch[o] = (SRL['CQ31'] / 1000.0, cn)
            setup(c, cn, ['D'], SRL['D'])
            setup(c, cn, ['CE'], SRL['CE'])
        elif re.match(r'RAM(32|64|128|256)', t):
            rd_addr = [pn for pn in conn if pn.startswith('ADDR') and pn != 'ADDRD'] or ['A']
            outs = [pn for pn, d in c['port_directions'].items() if d == 'output']
            for opn in outs:
                for o in bits_of(c, opn):
                    launch[o] = (LUTRAM['CQ'] / 1000.0, cn)
                    arcs[o] = [(b, pn, 'lut') for pn in rd_addr for b in bits_of(c, pn)]
            for pn in conn:
                if pn.startswith('DI') or pn == 'D':
                    setup(c, cn, [pn], LUTRAM['DI'])
            setup(c, cn, ['WE'], LUTRAM['WE'])
            setup(c, cn, ['ADDRD', 'DPRA'] if 'ADDRD' in conn else [], LUTRAM['ADDRD'])
        elif t in ('RAMB18E1', 'RAMB36E1'):
            for side, outs in (('A', ('DOADO', 'DOPADOP')), ('B', ('DOBDO', 'DOPBDOP'))):
                reg = param(c, f'DO{side}_REG', 0)
                for opn in outs:
                    for o in bits_of(c, opn):
                        launch[o] = ((BRAM['CQ_REG'] if reg else BRAM['CQ']) / 1000.0, cn)
            for pn in conn:
                if pn.startswith('CLK') or c['port_directions'].get(pn) != 'input':
                    continue
                ps = (BRAM['ADDR'] if pn.startswith(('ADDR', 'EN')) else
                      BRAM['WE'] if pn.startswith('WE') else
                      BRAM['DI'] if pn.startswith('DI') else
                      BRAM['REGCE'] if pn.startswith('REGCE') else BRAM['RSTREG'])
                setup(c, cn, [pn], ps)
        elif t == 'DSP48E1':
            req, arr = dsp_timing(c)
            outs = [b for pn in ('P', 'PCOUT', 'CARRYOUT', 'MULTSIGNOUT', 'CARRYCASCOUT',
                                 'PATTERNDETECT', 'PATTERNBDETECT') for b in bits_of(c, pn)]
            comb = []
            for pn, r in req.items():
                for b in bits_of(c, pn):
                    if r is not None:
                        ends.append((b, r / 1000.0, cn, pn))
                    else:
                        d = DSP_COMB_C_TO_P if pn in ('C', 'PCIN') else DSP_COMB_AB_TO_P
                        comb.append((b, pn, d / 1000.0))
            for o in outs:
                if arr is not None:
                    launch[o] = (arr / 1000.0, cn)
                arcs[o] = list(comb)
            for pn in conn:
                if pn.startswith(('CE', 'RST')) or pn in ('OPMODE', 'ALUMODE', 'INMODE',
                                                          'CARRYIN', 'CARRYINSEL'):
                    setup(c, cn, [pn], DSP_CTRL_SETUP)
            for pn in ('ACIN', 'BCIN'):
                for b in bits_of(c, pn):
                    ends.append((b, 0.3, cn, pn))
        elif t == 'IBUF':     # a top input (synth_xilinx's I/O buffer): the slice's flip-flop
            for o in bits_of(c, 'O'):
                launch[o] = (FF['CQ'] / 1000.0, cn)
        elif t == 'OBUF':     # a top output: into the slice's flip-flop
            setup(c, cn, ['I'], PORT_OUT_SETUP)
        elif t in ('BUFG', 'BUFGCTRL', 'VCC', 'GND', '$scopeinfo'):
            pass
        else:
            print(f'xc7_sta: unknown cell type {t} ({cn}): not timed', file=sys.stderr)

    for pc, d in net.ports.items():
        for b, (dc, _, _) in net.driver.items():
            if dc == pc and b in net.loads:   # an input with loads (clk has none: clock pins)
                launch[b] = (FF['CQ'] / 1000.0, pc)
    for b, ls in net.loads.items():
        for (pc, pn, _) in ls:
            if pc in net.ports:
                ends.append((b, PORT_OUT_SETUP / 1000.0, pc, pn))

    # Arrival times in topological order (Kahn), bits with no launch and no arcs are
    # constants or ports: they start nothing.
    arrival, pred = {}, {}
    users = collections.defaultdict(list)
    indeg = {}
    for o, ins in arcs.items():
        indeg[o] = len(ins)
        for (b, pn, d) in ins:
            users[b].append(o)
    ready = [b for b in set(launch) | {b for ins in arcs.values() for (b, _, _) in ins}
             if indeg.get(b, 0) == 0]
    for b in ready:
        if b in launch:
            arrival[b] = launch[b][0]
            pred[b] = ('launch', launch[b][1])
    done = set()
    stack = list(ready)
    while stack:
        b = stack.pop()
        if b in done:
            continue
        done.add(b)
        for o in users[b]:
            indeg[o] -= 1
            if indeg[o] == 0:
                evaluate(net, o, arcs[o], arrival, pred, launch)
                stack.append(o)
    loops = [o for o, n in indeg.items() if n > 0]
    if loops:
        print(f'xc7_sta: {len(loops)} bits in combinational loops, not timed', file=sys.stderr)
    return arrival, pred, ends


def evaluate(net, o, ins, arrival, pred, launch):
    drv = net.driver.get(o)
    cell = drv[0] if drv else None
    timed = []
    for (b, pn, d) in ins:
        if b in arrival:
            timed.append((arrival[b] + net.wire(b, cell, pn), b, d))
    best, bp = None, None
    if o in launch:
        best, bp = launch[o][0], ('launch', launch[o][1])
    if timed and timed[0][2] == 'lut':
        timed.sort(reverse=True)            # latest input on the fastest pin
        for k, (a, b, _) in enumerate(timed):
            t = a + LUT_PINS[min(k, 5)] / 1000.0
            if best is None or t > best:
                best, bp = t, (b, cell)
    else:
        for (a, b, d) in timed:
            t = a + d
            if best is None or t > best:
                best, bp = t, (b, cell)
    if best is not None:
        arrival[o] = best
        pred[o] = bp


def trace(pred, b):
    path = []
    while b in pred:
        kind, cell = pred[b]
        if kind == 'launch':
            path.append((cell, b))
            break
        path.append((cell, b))
        b = kind
    return list(reversed(path))


def rtl_lines(net, path):
    out = []
    for cn, _ in path:
        if cn not in net.cells:
            continue
        for part in net.cells[cn].get('attributes', {}).get('src', '').split('|'):
            m = re.match(r'(.*?):(\d+)', part)
            if m and 'share/yosys' not in m.group(1) and 'techlibs' not in m.group(1):
                tag = f"{m.group(1).split('/')[-1]}:{m.group(2)}"
                if tag not in out:
                    out.append(tag)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('netlist')
    ap.add_argument('top')
    ap.add_argument('--period', type=float, default=6.0, help='clock period, ns (default 6.0)')
    ap.add_argument('--paths', type=int, default=5, help='worst paths to print (default 5)')
    ap.add_argument('--fanout', type=int, default=5, help='highest-fanout nets to print')
    ap.add_argument('--max-path', type=float, default=None,
                    help='fail above this path delay, ns (default: the period minus the uncertainty)')
    ap.add_argument('--no-fail', action='store_true', help='exit 0 even when a path fails')
    a = ap.parse_args()

    mod = json.load(open(a.netlist))['modules'][a.top]
    net = Netlist(mod)
    arrival, pred, ends = analyse(net)
    budget = a.period - CLOCK_UNCERTAINTY
    limit = budget if a.max_path is None else a.max_path
    paths = []
    for (b, su, cn, pn) in ends:
        if b not in arrival:
            continue
        t = arrival[b] + net.wire(b, cn, pn) + su
        paths.append((t, b, cn, pn))
    paths.sort(key=lambda p: -p[0])
    if not paths:
        print('xc7_sta: no register-to-register paths')
        return 1
    worst = paths[0][0]
    print(f'xc7_sta {a.top}: {len(paths)} timed endpoints, period {a.period:.2f} ns '
          f'(- {CLOCK_UNCERTAINTY} ns uncertainty), worst path {worst:.2f} ns, '
          f'WNS {budget - worst:+.2f} ns, Fmax {1000.0 / (worst + CLOCK_UNCERTAINTY):.1f} MHz, '
          f'limit {limit:.2f} ns (pessimistic model: see xc7_sta.py)')
    seen, shown = set(), 0
    for (t, b, cn, pn) in paths:
        path = trace(pred, b)
        lines = rtl_lines(net, path)
        key = (tuple(lines), net.type(cn), pn)   # one line per family of paths
        if key in seen:
            continue
        seen.add(key)
        shown += 1
        levels = collections.Counter(
            ('LUT' if net.type(c).startswith('LUT') else net.type(c)) for c, _ in path)
        start = path[0][0] if path else '?'
        print(f'{t:6.2f} ns  slack {budget - t:+.2f}  '
              f'{net.type(start)} '
              f'{net.netname.get(path[0][1], "") if path else ""} -> '
              f'{net.type(cn)}.{pn} {net.netname.get(b, b)}')
        print('          cells: ' + ', '.join(f'{k} {v}' for k, v in levels.most_common()))
        print('          rtl:   ' + ' > '.join(lines[:12]) + (' ...' if len(lines) > 12 else ''))
        if shown >= a.paths:
            break
    if a.fanout:
        fo = sorted(((net.fanout[b], b) for b in net.loads if b in net.driver), reverse=True)
        print('highest fanout: ' + ', '.join(f'{net.netname.get(b, b)} {n}' for n, b in fo[:a.fanout]))
    big = sum(1 for b in net.loads if b in net.driver and net.fanout[b] > MAX_FANOUT)
    print(f'nets above {MAX_FANOUT} loads (costed unreplicated): {big}')
    if worst > limit and not a.no_fail:
        print(f'xc7_sta: FAIL: {worst:.2f} ns > {limit:.2f} ns')
        return 1
    print('xc7_sta: PASS' if worst <= limit else 'xc7_sta: over the limit (--no-fail)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
