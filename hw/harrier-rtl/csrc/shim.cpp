// extern "C" shim around the Verilated harris_core: one call per clock cycle.
// Inputs are applied, the rising edge is evaluated, and the outputs (all registered in
// harris_core) are read back, so the caller sees the state for the next cycle.
//
// Compiled once per Verilated build of the core (build.rs): VTOP is the model's class
// (Verilator's --prefix) and HC(name) the prefix of this build's C functions, so that
// two builds (NMS_LOG = 1 and 0) link into one program.
#include <cstdint>
#ifndef VTOP
#define VTOP Vharris_core
#define HC(name) hc_##name
#endif
#define HC_STR_(x) #x
#define HC_STR(x) HC_STR_(x)
#define HC_CAT_(a, b) a##b
#define HC_CAT(a, b) HC_CAT_(a, b)
#define VROOT HC_CAT(VTOP, ___024root)
#include HC_STR(VTOP.h)
#include "verilated.h"
#include HC_STR(VROOT.h)

extern "C" {

struct HcIn {
    uint32_t rst;
    uint32_t s_tdata, s_tvalid, s_tlast;
    uint32_t m_tready;
    uint32_t awaddr, awvalid, wdata, wstrb, wvalid, bready;
    uint32_t araddr, arvalid, rready;
};

struct HcOut {
    uint64_t m_tdata;
    uint32_t s_tready;
    uint32_t m_tvalid, m_tlast, m_tkeep;
    uint32_t awready, wready, bvalid, bresp;
    uint32_t arready, rdata, rvalid, rresp;
    uint32_t irq;
};

// Stage outputs sampled in a cycle where the pipeline advances (ce high): each slot
// is seen exactly once. Tags: [15:0] column, [31:16] row, [32] fin, [33] live.
struct HcTaps {
    uint64_t tag_i, tag_s, tag_r;
    int32_t ix, iy;
    int32_t sxx, syy, sxy;
    int32_t score;
    uint32_t ce;
};

#define Hc HC(handle)  // one name per build: the struct holds that build's class
struct Hc {
    VerilatedContext ctx;
    VTOP* top;
};

static void read_out(const VTOP* t, HcOut* o) {
    o->m_tdata = t->m_axis_tdata;
    o->s_tready = t->s_axis_tready;
    o->m_tvalid = t->m_axis_tvalid;
    o->m_tlast = t->m_axis_tlast;
    o->m_tkeep = t->m_axis_tkeep;
    o->awready = t->s_axil_awready;
    o->wready = t->s_axil_wready;
    o->bvalid = t->s_axil_bvalid;
    o->bresp = t->s_axil_bresp;
    o->arready = t->s_axil_arready;
    o->rdata = t->s_axil_rdata;
    o->rvalid = t->s_axil_rvalid;
    o->rresp = t->s_axil_rresp;
    o->irq = t->irq;
}

void* HC(new)(void) {
    Hc* h = new Hc();
    h->top = new VTOP(&h->ctx, "harris_core");
    h->top->clk = 0;
    h->top->eval();
    return h;
}

void HC(free)(void* p) {
    Hc* h = static_cast<Hc*>(p);
    h->top->final();
    delete h->top;
    delete h;
}

static int32_t sext(uint32_t v, int bits) {
    uint32_t m = 1u << (bits - 1);
    v &= (bits == 32) ? 0xffffffffu : ((1u << bits) - 1);
    return (int32_t)((v ^ m) - m);
}

void HC(step_taps)(void* p, const HcIn* in, HcOut* out, HcTaps* taps);

void HC(step)(void* p, const HcIn* in, HcOut* out) {
    HC(step_taps)(p, in, out, nullptr);
}

void HC(step_taps)(void* p, const HcIn* in, HcOut* out, HcTaps* taps) {
    Hc* h = static_cast<Hc*>(p);
    VTOP* t = h->top;
    t->rst = in->rst;
    t->s_axis_tdata = in->s_tdata;
    t->s_axis_tvalid = in->s_tvalid;
    t->s_axis_tlast = in->s_tlast;
    t->m_axis_tready = in->m_tready;
    t->s_axil_awaddr = in->awaddr;
    t->s_axil_awprot = 0;
    t->s_axil_awvalid = in->awvalid;
    t->s_axil_wdata = in->wdata;
    t->s_axil_wstrb = in->wstrb;
    t->s_axil_wvalid = in->wvalid;
    t->s_axil_bready = in->bready;
    t->s_axil_araddr = in->araddr;
    t->s_axil_arprot = 0;
    t->s_axil_arvalid = in->arvalid;
    t->s_axil_rready = in->rready;
    t->clk = 0;
    t->eval();
    if (taps) {
        const VROOT* r = t->rootp;
        taps->ce = r->harris_core__DOT__ce;
        taps->tag_i = r->harris_core__DOT__tag1;
        taps->tag_s = r->harris_core__DOT__tag3;
        taps->tag_r = r->harris_core__DOT__tag4;
        taps->ix = sext(r->harris_core__DOT__ix, 20);
        taps->iy = sext(r->harris_core__DOT__iy, 20);
        taps->sxx = (int32_t)r->harris_core__DOT__sxx;
        taps->syy = (int32_t)r->harris_core__DOT__syy;
        taps->sxy = sext(r->harris_core__DOT__sxy, 25);
        taps->score = (int32_t)r->harris_core__DOT__score;
    }
    t->clk = 1;
    t->eval();
    read_out(t, out);
}

}  // extern "C"
