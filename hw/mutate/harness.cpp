// hw/mutate: the mutation sweep's bench. Drives the Verilated mutant netlist (every mutant in
// one model, chosen by its `mutsel` input: 0 is the unmutated core) through a command script
// (written by gen.py) and logs everything it observes: AXI-Lite read data and responses,
// every m_axis beat (data, keep, last), irq. The sweep compares the log with the unmutated
// core's, whose records gen.py checks against harrier-sim once.
//
//   harness SCRIPT MUTSEL           # the log on stdout; exit 0 (a timeout is logged, not fatal)
//   harness SCRIPT MUTSEL GOLDEN    # the same, compared line by line with GOLDEN as it goes:
//                                   # at the first difference, both lines on stdout and exit 1
//
// Commands (one a line): reset N | w ADDR DATA [STRB] | r ADDR | irq | idle N
//   | stall GAP_PCT STALL_PCT SEED | taps W H
//   | frame FILE [at BEATS ADDR DATA | read BEATS ADDR | set BEATS ADDR DATA] [set ...]...
//         [reset BEATS N [delay D]] [then FILE2]...
//   | bready 0|1 | bdelay N | rreset ADDR N
// `bready 1` holds BREADY high between writes too (AXI lets a master assert it before BVALID).
// `bdelay N`: BREADY raised only N cycles after the write's handshakes (a slow master; BVALID
// must wait for it). `rreset ADDR N`: a read of ADDR with rst held for N cycles from the cycle
// its ARREADY is seen (the reset edge takes the accepted read's strobe), then RREADY held for
// 20 cycles: any RVALID then is logged (a reset must cancel the read).
// `frame` streams FILE's bytes as one transfer (TLAST on the last) and waits for the end-of-frame
// record (a beat with TLAST) after its last byte; `at` writes ADDR once BEATS bytes are taken;
// `then` streams FILE2 right behind FILE (its own TLAST; back to back, as a DMA queue does);
// it may come again (three or more transfers), and so may `set` (after the first option, each
// further `set` is written in turn once the one before it is done and BEATS bytes are taken).
// `reset BEATS N`: once BEATS bytes are taken (and the writes are done), the input stops and
// rst is held for N cycles: the command ends there (no end-of-frame record); `delay D` puts it
// D cycles later (the input going on meanwhile).
// The stage outputs (Ix, Iy; Sxx, Syy, Sxy; the score: the wires the co-simulation taps, made
// ports by run.sh's `expose`) are sampled in every enabled cycle, by their tag's window centre,
// inside the region where SPEC.md defines them for a W x H frame (`taps W H`; Ix, Iy: 3 from the
// border; S: 5; the score everywhere, the RTL masks it), and each frame logs a checksum of each.
#include <cstdarg>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <algorithm>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>
#include "Vmut.h"
#include "verilated.h"

static Vmut* t;
static std::ifstream golden;
static bool compare = false;
static long out_line = 0;
// every observation goes through here: printed, and compared with the golden log if given
static void out(const char* fmt, ...) {
    char buf[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    fputs(buf, stdout);
    out_line++;
    if (compare) {
        std::string want, got = buf;
        if (!got.empty() && got.back() == '\n') got.pop_back();
        if (!std::getline(golden, want) || want != got) {
            printf("DIFF line %ld: want \"%s\"\n", out_line, want.c_str());
            exit(1);
        }
    }
}
static uint64_t cyc = 0;
static uint32_t lcg = 1, gap_pct = 0, stall_pct = 0;
static uint32_t rnd() { lcg = lcg * 1103515245u + 12345u; return (lcg >> 16) & 0x7fff; }

// stream source
static std::vector<uint8_t> src;
static size_t src_i = 0;
static std::vector<size_t> src_mids;  // the ends of the transfers before the last
static bool src_on = false;
// AXI-Lite master: one operation at a time
enum { A_IDLE, A_W, A_B, A_AR, A_R };
static int ax = A_IDLE;
static bool aw_done, w_done, bready_hold = false;
static uint32_t b_delay = 0, b_wait = 0;
static uint32_t a_addr, a_data, a_strb, r_data, r_resp, b_resp;
static bool eof_seen_beat = false;
static bool timed_out = false;

struct Sum {
    uint64_t h = 1469598103934665603ull, n = 0;
    void add(uint64_t v) { for (int i = 0; i < 8; i++) { h ^= (v >> (8 * i)) & 0xff; h *= 1099511628211ull; } n++; }
};
static Sum sum_d, sum_s, sum_r;
static uint32_t tap_w = 0, tap_h = 0;
static int64_t sext(uint64_t v, int bits) { uint64_t m = 1ull << (bits - 1); v &= (1ull << bits) - 1; return (int64_t)((v ^ m) - m); }
// the frame position of the window centre `off` slots before the tag's slot (as harrier-rtl's)
static bool centre(uint64_t tag, uint32_t off, uint32_t& cx, uint32_t& cy) {
    uint32_t x = tag & 0xffff, y = (tag >> 16) & 0xffff;
    if (!((tag >> 33) & 1) || x < off || y < off || y - off >= tap_h || x >= tap_w) return false;
    cx = x - off; cy = y - off;
    return true;
}
static void taps() {
    if (!t->ce) return;
    uint32_t cx, cy;
    auto key = [&](uint64_t v) { return ((uint64_t)cy << 48) ^ ((uint64_t)cx << 32) ^ v; };
    if (centre(t->tag1, 3, cx, cy) && cx >= 3 && cx + 3 < tap_w && cy >= 3 && cy + 3 < tap_h) {
        sum_d.add(key((uint32_t)sext(t->ix, 20)));
        sum_d.add(key((uint32_t)sext(t->iy, 20)));
    }
    if (centre(t->tag3, 5, cx, cy) && cx >= 5 && cx + 5 < tap_w && cy >= 5 && cy + 5 < tap_h) {
        sum_s.add(key(t->sxx)); sum_s.add(key(t->syy)); sum_s.add(key((uint32_t)sext(t->sxy, 25)));
    }
    if (centre(t->tag4, 5, cx, cy)) sum_r.add(key((uint32_t)t->score));
}

static void tick() {
    // inputs for this edge (outputs read now are those after the previous edge)
    bool in_v = src_on && src_i < src.size() && !(gap_pct && (rnd() % 100) < gap_pct);
    t->s_axis_tvalid = in_v;
    t->s_axis_tdata = in_v ? src[src_i] : 0;
    t->s_axis_tlast = in_v && (src_i + 1 == src.size()
                               || std::find(src_mids.begin(), src_mids.end(), src_i + 1) != src_mids.end());
    bool rdy = !(stall_pct && (rnd() % 100) < stall_pct);
    t->m_axis_tready = rdy;
    t->s_axil_awvalid = ax == A_W && !aw_done;
    t->s_axil_awaddr = a_addr;
    t->s_axil_wvalid = ax == A_W && !w_done;
    t->s_axil_wdata = a_data;
    t->s_axil_wstrb = a_strb;
    t->s_axil_bready = (ax == A_B && b_wait >= b_delay) || bready_hold;
    t->s_axil_arvalid = ax == A_AR;
    t->s_axil_araddr = a_addr;
    t->s_axil_rready = ax == A_R;
    // handshakes at this edge: valid now and ready from before the edge (registered outputs)
    bool in_hs = in_v && t->s_axis_tready;
    bool out_hs = rdy && t->m_axis_tvalid;
    uint64_t od = t->m_axis_tdata;
    uint32_t ok = t->m_axis_tkeep, ol = t->m_axis_tlast;
    bool aw_hs = t->s_axil_awvalid && t->s_axil_awready, w_hs = t->s_axil_wvalid && t->s_axil_wready;
    bool b_hs = t->s_axil_bready && t->s_axil_bvalid, ar_hs = t->s_axil_arvalid && t->s_axil_arready;
    bool r_hs = t->s_axil_rready && t->s_axil_rvalid;
    uint32_t rd = t->s_axil_rdata, rr = t->s_axil_rresp, br = t->s_axil_bresp;
    t->clk = 0; t->eval();
    taps();
    t->clk = 1; t->eval();
    cyc++;
    if (in_hs) src_i++;
    if (out_hs) {
        out("b %016llx %02x %u\n", (unsigned long long)od, ok, ol);
        if (ol) eof_seen_beat = true;
    }
    if (ax == A_W) { aw_done |= aw_hs; w_done |= w_hs; if (aw_done && w_done) { ax = A_B; b_wait = 0; } }
    else if (ax == A_B && b_hs) { b_resp = br; ax = A_IDLE; }
    else if (ax == A_B) b_wait++;
    else if (ax == A_AR && ar_hs) ax = A_R;
    else if (ax == A_R && r_hs) { r_data = rd; r_resp = rr; ax = A_IDLE; }
}

static bool wait_axil(uint64_t limit = 2000) {
    uint64_t c0 = cyc;
    while (ax != A_IDLE) { tick(); if (cyc - c0 > limit) { out("timeout axil\n"); timed_out = true; return false; } }
    return true;
}
static void start_w(uint32_t addr, uint32_t data, uint32_t strb) {
    ax = A_W; aw_done = w_done = false; a_addr = addr; a_data = data; a_strb = strb;
}

int main(int argc, char** argv) {
    if (argc != 3 && argc != 4) { fprintf(stderr, "usage: harness SCRIPT MUTSEL [GOLDEN]\n"); return 2; }
    if (argc == 4) {
        golden.open(argv[3]);
        if (!golden) { fprintf(stderr, "harness: cannot read %s\n", argv[3]); return 2; }
        compare = true;
    }
    Verilated::commandArgs(1, argv);
    t = new Vmut;
    t->mutsel = strtoul(argv[2], nullptr, 0);
    t->clk = 0; t->rst = 1; t->eval();
    std::ifstream f(argv[1]);
    if (!f) { fprintf(stderr, "harness: cannot read %s\n", argv[1]); return 2; }
    std::string dir = argv[1];
    dir = dir.substr(0, dir.find_last_of('/') + 1);
    std::string line;
    while (!timed_out && std::getline(f, line)) {
        std::istringstream ss(line);
        std::string op; ss >> op;
        if (op.empty() || op[0] == '#') continue;
        out("# %s\n", line.c_str());
        if (op == "reset") { int n; ss >> n; t->rst = 1; for (int i = 0; i < n; i++) tick(); t->rst = 0; }
        else if (op == "idle") { int n; ss >> n; for (int i = 0; i < n; i++) tick(); }
        else if (op == "stall") { ss >> gap_pct >> stall_pct >> lcg; }
        else if (op == "taps") { ss >> tap_w >> tap_h; }
        else if (op == "bready") { int v = 0; ss >> v; bready_hold = v != 0; }
        else if (op == "bdelay") { ss >> b_delay; }
        else if (op == "rreset") {
            uint32_t a; int n = 1; ss >> std::hex >> a >> std::dec >> n; ax = A_AR; a_addr = a;
            uint64_t c0 = cyc;
            while (!t->s_axil_arready && cyc - c0 < 100) tick();
            t->rst = 1; for (int i = 0; i < n; i++) tick(); t->rst = 0;
            ax = A_R;   // RREADY high: a read the reset did not cancel would complete
            for (int i = 0; i < 20 && ax == A_R; i++) tick();
            if (ax == A_IDLE) out("rd %08x %x after the reset\n", r_data, r_resp); else out("no read after the reset\n");
            ax = A_IDLE;
        }
        else if (op == "irq") { out("irq %u\n", (unsigned)t->irq); }
        else if (op == "w") {
            uint32_t a, d, s = 0xf; ss >> std::hex >> a >> d; if (!(ss >> s)) s = 0xf;
            start_w(a, d, s);
            if (wait_axil()) out("wr %x\n", b_resp);
        } else if (op == "r") {
            uint32_t a; ss >> std::hex >> a; ax = A_AR; a_addr = a;
            if (wait_axil()) out("rd %08x %x\n", r_data, r_resp);
        } else if (op == "frame") {
            std::string file, at; ss >> file;
            // `at N ADDR DATA`: a write at beat N; `read N ADDR`: a read there (a register seen
            // mid-frame: BUSY, the counters before the frame's end)
            // `set N ADDR DATA`: a write at beat N that the frame's end does not wait on (a
            // setting for the transfer behind, `then`); the options may come together
            long at_beats = -1; uint32_t at_addr = 0, at_data = 0;
            bool at_read = false, at_set = false;
            std::vector<std::string> files2;
            struct More { long beats; uint32_t addr, data; };
            std::vector<More> more;   // the second and later `set`s, in turn
            long rst_beats = -1, rst_n = 0, rst_delay = 0;
            while (ss >> at) {
                if (at == "then") { std::string f2; ss >> f2; files2.push_back(f2); }
                else if (at == "set" && at_beats >= 0) {
                    More m; ss >> std::dec >> m.beats >> std::hex >> m.addr >> m.data; more.push_back(m);
                }
                else if (at == "reset") ss >> std::dec >> rst_beats >> rst_n;
                else if (at == "delay") ss >> std::dec >> rst_delay;
                else if (at == "read") { at_read = true; ss >> std::dec >> at_beats >> std::hex >> at_addr; }
                else { at_set = at == "set"; ss >> std::dec >> at_beats >> std::hex >> at_addr >> at_data; }
            }
            std::ifstream bf(dir + file, std::ios::binary);
            if (!bf) { fprintf(stderr, "harness: cannot read %s\n", (dir + file).c_str()); return 2; }
            src.assign(std::istreambuf_iterator<char>(bf), std::istreambuf_iterator<char>());
            src_mids.clear();
            for (const std::string& file2 : files2) {
                std::ifstream bf2(dir + file2, std::ios::binary);
                if (!bf2) { fprintf(stderr, "harness: cannot read %s\n", (dir + file2).c_str()); return 2; }
                src_mids.push_back(src.size());
                src.insert(src.end(), std::istreambuf_iterator<char>(bf2), std::istreambuf_iterator<char>());
            }
            sum_d = sum_s = sum_r = Sum();
            src_i = 0; src_on = true; eof_seen_beat = false;
            uint64_t c0 = cyc, limit = 8 * src.size() + 4000;
            // done: a TLAST beat after the last byte is taken; with `at`, a TLAST beat after the
            // write, and (if the write keeps ENABLE, so the core drops to TLAST) every byte taken
            bool started = false, wrote = at_beats < 0, eof_after = false;
            bool keep = at_beats >= 0 && !at_read && (at_data & 1);
            size_t mi = 0; bool m_on = false;
            while (true) {
                if (rst_beats >= 0 && (long)src_i >= rst_beats && wrote && !m_on && ax == A_IDLE && rst_delay-- <= 0) {
                    src_on = false;
                    t->rst = 1; for (long i = 0; i < rst_n; i++) tick(); t->rst = 0;
                    out("reset after %zu\n", src_i);
                    break;
                }
                if (!started && at_beats >= 0 && (long)src_i >= at_beats && ax == A_IDLE) {
                    if (at_read) { ax = A_AR; a_addr = at_addr; } else start_w(at_addr, at_data, 0xf);
                    started = true;
                }
                bool m_go = wrote && !m_on && mi < more.size() && (long)src_i >= more[mi].beats && ax == A_IDLE;
                if (m_go) { start_w(more[mi].addr, more[mi].data, 0xf); m_on = true; }
                eof_seen_beat = false;
                tick();
                if (started && !wrote && ax == A_IDLE) {
                    wrote = true;
                    if (at_read) out("rd %08x %x\n", r_data, r_resp); else out("wr %x\n", b_resp);
                }
                if (m_on && ax == A_IDLE) { m_on = false; mi++; out("wr %x\n", b_resp); }
                bool all = src_i >= src.size();
                bool plain = at_beats < 0 || at_set;
                bool armed = plain ? all : started;
                if (armed && eof_seen_beat) eof_after = true;
                if (eof_after && wrote && mi == more.size() && (plain || !keep || all)) break;
                if (cyc - c0 > limit) { out("timeout frame %zu/%zu\n", src_i, src.size()); timed_out = true; break; }
            }
            src_on = false;
            out("taken %zu\n", src_i);
            out("taps deriv %016llx %llu smooth %016llx %llu score %016llx %llu\n",
                (unsigned long long)sum_d.h, (unsigned long long)sum_d.n, (unsigned long long)sum_s.h,
                (unsigned long long)sum_s.n, (unsigned long long)sum_r.h, (unsigned long long)sum_r.n);
        } else { fprintf(stderr, "harness: bad command: %s\n", line.c_str()); return 2; }
    }
    // drain: anything more the core sends within a while
    for (int i = 0; i < 300 && !timed_out; i++) tick();
    out("end\n");
    t->final();
    delete t;
    return 0;
}
