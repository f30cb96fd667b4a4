`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_core: one Harris corner core (hw/SPEC.md), one pixel per clock.
//
//   s_axis (8-bit pixels) -> axis_skid -> harris_frame (frame control) -> harris_deriv
//     (7x7, factored) -> harris_products (G, products) -> harris_smooth (5x5, factored)
//     -> harris_score -> harris_nms (threshold + 5x5 NMS) -> harris_fit (sub-pixel fit,
//     pipelined divider) -> harris_recpack (records) -> harris_recfifo (FIFO)
//     -> harris_grid (per-cell selection, SPEC.md §5b; GRID = 1, with a skid word)
//     -> harris_serial (2 beats/record)
//     -> m_axis (64-bit records)
//   s_axil -> axil_slave -> harris_regs
//
// This module only composes them: the registered reset, the datapath reset (SOFT_RESET)
// and the core's latency, the sum of its parts' (harris_latency.vh, from spec.rs).
//
// Every datapath register advances on one clock enable `ce`, one slot per enabled
// cycle; a slot is a raster position, carried along as a tag (column, row, live, fin).
// Windows are formed over the linear slot stream with line buffers of exactly WIDTH
// columns, and each stage masks by the tag of its window centre, so "valid windows
// only" (SPEC.md §2) costs no special border logic. A frame is W*H input slots (zeros
// after an early TLAST), then W+1 flush slots, the last of which carries `fin`; the
// end-of-frame record follows when `fin` leaves the pipeline. `ce` falls only when the
// input has no beat or the record FIFO is nearly full (output backpressure).
module harris_core #(
    parameter integer MAX_WIDTH   = 2048,  // largest WIDTH, pixels (line-buffer depth); 16 ..= 16384, power of 2 for BRAM economy
    parameter integer MAX_HEIGHT  = 2048,  // largest HEIGHT, lines; 16 ..= 16384
    parameter integer DERIV_SIZE  = 7,     // derivative kernel side; this build: 7 (Sobel-7)
    parameter integer SMOOTH_SIZE = 5,     // smoothing kernel side; this build: 5 (binomial)
    parameter integer NMS_SIZE    = 5,     // NMS window side; this build: 5
    parameter integer NMS_LOG     = 1,     // 1: logarithmic NMS, 0: factored (linear)
    parameter integer FIFO_DEPTH  = 32,    // output records buffered; power of 2, >= 4
    parameter integer MIN_SIZE    = 16,    // smallest legal WIDTH, HEIGHT (SPEC: 16); formal
                                           // builds only set it lower (short legal frames)
    parameter integer GRID        = 0      // 1: the per-cell grid (SPEC.md §5b, harris_grid);
                                           // 0: GRID reads 0, CAPS.GRID is 0 (the default)
) (
    input  wire        clk,
    input  wire        rst,            // synchronous, active high

    input  wire [7:0]  s_axis_tdata,
    input  wire        s_axis_tvalid,
    output wire        s_axis_tready,
    input  wire        s_axis_tlast,

    output wire [63:0] m_axis_tdata,
    output wire [7:0]  m_axis_tkeep,
    output wire        m_axis_tvalid,
    input  wire        m_axis_tready,
    output wire        m_axis_tlast,

    input  wire [11:0] s_axil_awaddr,
    input  wire [2:0]  s_axil_awprot,
    input  wire        s_axil_awvalid,
    output wire        s_axil_awready,
    input  wire [31:0] s_axil_wdata,
    input  wire [3:0]  s_axil_wstrb,
    input  wire        s_axil_wvalid,
    output wire        s_axil_wready,
    output wire [1:0]  s_axil_bresp,
    output wire        s_axil_bvalid,
    input  wire        s_axil_bready,
    input  wire [11:0] s_axil_araddr,
    input  wire [2:0]  s_axil_arprot,
    input  wire        s_axil_arvalid,
    output wire        s_axil_arready,
    output wire [31:0] s_axil_rdata,
    output wire [1:0]  s_axil_rresp,
    output wire        s_axil_rvalid,
    input  wire        s_axil_rready,

    output wire        irq
);
    localparam integer AW    = $clog2(MAX_WIDTH);
    localparam integer FAW   = $clog2(FIFO_DEPTH);
    localparam integer TAG_W = 34;
`include "harris_latency.vh"  // the parts' latencies (generated from spec.rs)
    localparam [31:0] CAPS_VALUE = DERIV_SIZE | (SMOOTH_SIZE << 8) | (NMS_SIZE << 16)
                                 | (8 << 24) | (NMS_LOG << 28) | ((GRID != 0 ? 1 : 0) << 29);
    localparam [31:0] MAX_SIZE_VALUE = MAX_WIDTH | (MAX_HEIGHT << 16);
    // The core's latency (SPEC.md §6, spec::tail_cycles): the cycles a frame of W x H
    // pixels takes beyond W·H + W when nothing stalls, composed of its parts' latencies
    // (harris_latency.vh, generated from spec.rs). Its stage outputs are a slot's values
    // DATAPATH_LATENCY enabled cycles after its tag enters.
    localparam integer DATAPATH_LATENCY = LATENCY_DERIV + LATENCY_PRODUCTS + LATENCY_SMOOTH
                                        + LATENCY_SCORE + LATENCY_NMS + LATENCY_FIT;
    localparam integer PIPE_LATENCY = LATENCY_SKID + LATENCY_FRAME + LATENCY_FIN
                                    + DATAPATH_LATENCY + LATENCY_RECFIFO + LATENCY_SERIAL;

    initial begin
        if (MAX_WIDTH < 16 || MAX_WIDTH > 16384 || MAX_HEIGHT < 16 || MAX_HEIGHT > 16384) begin
            $error("harris_core: MAX_WIDTH, MAX_HEIGHT must be in 16..16384 (instance %m)");
            $finish;
        end
        if (DERIV_SIZE != 7 || SMOOTH_SIZE != 5 || NMS_SIZE != 5) begin
            $error("harris_core: this build implements DERIV_SIZE 7, SMOOTH_SIZE 5, NMS_SIZE 5 (instance %m)");
            $finish;
        end
        if (FIFO_DEPTH < 4 || (1 << FAW) != FIFO_DEPTH) begin
            $error("harris_core: FIFO_DEPTH must be a power of 2, >= 4 (instance %m)");
            $finish;
        end
        if (PIPE_LATENCY != SPEC_PIPE_LATENCY) begin
            $error("harris_core: the parts' latencies sum to %0d, spec::PIPE_LATENCY is %0d (instance %m)",
                   PIPE_LATENCY, SPEC_PIPE_LATENCY);
            $finish;
        end
        if (MIN_SIZE < 1 || MIN_SIZE > 16) begin
            $error("harris_core: MIN_SIZE must be in 1..16 (instance %m)");
            $finish;
        end
    end

    // The reset, registered here (from the block design's reset register, it would otherwise
    // reach ~600 loads straight from the port): the core leaves reset one cycle after rst
    // falls. Vivado replicates it to at most max_fanout loads a copy; set at configuration.
    (* max_fanout = 400 *) reg rst_l = 1'b1;
    always @(posedge clk) rst_l <= rst;
    // the frame controller's copy (inverted, so that synthesis keeps it apart from rst_l):
    // its predicted enable ce_nx is off rst_l's 400-load net
    (* max_fanout = 50 *) reg rst_fn = 1'b0;
    always @(posedge clk) rst_fn <= !rst;

    // ------------------------------------------------------------------ registers
    wire        reg_wr, reg_rd;
    wire [11:0] reg_waddr, reg_raddr;
    wire [31:0] reg_wword;
    wire        reg_raddr_low;
    wire [31:0] reg_wdata, reg_rdata;
    wire [3:0]  reg_wstrb;
    wire        ctrl_enable, ctrl_enable_nx, ctrl_irq_en, soft_reset, clear_counters;
    wire [15:0] cfg_width, cfg_height, cfg_k;
    wire [31:0] cfg_threshold, cfg_max_corners;
    wire [4:0]  cfg_cols, cfg_rows;
    wire [3:0]  cfg_per_cell;
    wire [4:0]  st_flags;
    wire [31:0] cnt_frames, cnt_corners, cnt_detected, cnt_cycles, cnt_size_errors;
    wire        st_busy;
    wire        done_set;
    wire        bad_cfg;   // WIDTH, HEIGHT or K out of range: checked and registered in harris_regs

    axil_slave #(.ADDR_WIDTH(12)) axil (
        .clk(clk), .rst(rst_l),
        .s_axil_awaddr(s_axil_awaddr), .s_axil_awprot(s_axil_awprot),
        .s_axil_awvalid(s_axil_awvalid), .s_axil_awready(s_axil_awready),
        .s_axil_wdata(s_axil_wdata), .s_axil_wstrb(s_axil_wstrb),
        .s_axil_wvalid(s_axil_wvalid), .s_axil_wready(s_axil_wready),
        .s_axil_bresp(s_axil_bresp), .s_axil_bvalid(s_axil_bvalid), .s_axil_bready(s_axil_bready),
        .s_axil_araddr(s_axil_araddr), .s_axil_arprot(s_axil_arprot),
        .s_axil_arvalid(s_axil_arvalid), .s_axil_arready(s_axil_arready),
        .s_axil_rdata(s_axil_rdata), .s_axil_rresp(s_axil_rresp),
        .s_axil_rvalid(s_axil_rvalid), .s_axil_rready(s_axil_rready),
        .reg_wr(reg_wr), .reg_waddr(reg_waddr), .reg_wdata(reg_wdata), .reg_wstrb(reg_wstrb),
        .reg_rd(reg_rd), .reg_raddr(reg_raddr), .reg_rdata(reg_rdata),
        .reg_wword(reg_wword), .reg_raddr_low(reg_raddr_low)
    );
    wire unused_rd = &{1'b0, reg_rd, ctrl_irq_en};  // irq is formed in harris_regs

    harris_regs #(.CAPS_VALUE(CAPS_VALUE), .MAX_SIZE_VALUE(MAX_SIZE_VALUE), .MIN_SIZE(MIN_SIZE),
                  .GRID(GRID)) regs (
        .clk(clk), .rst(rst_l),
        .reg_wr(reg_wr), .reg_waddr(reg_waddr), .reg_wdata(reg_wdata), .reg_wstrb(reg_wstrb),
        .reg_raddr(reg_raddr), .reg_rdata(reg_rdata),
        .reg_wword(reg_wword), .reg_raddr_low(reg_raddr_low),
        .ctrl_enable(ctrl_enable), .ctrl_enable_nx(ctrl_enable_nx), .ctrl_irq_en(ctrl_irq_en),
        .soft_reset(soft_reset), .soft_reset_nx(soft_reset_nx), .clear_counters(clear_counters),
        .cfg_width(cfg_width), .cfg_height(cfg_height), .cfg_threshold(cfg_threshold),
        .cfg_k(cfg_k), .cfg_max_corners(cfg_max_corners),
        .cfg_cols(cfg_cols), .cfg_rows(cfg_rows), .cfg_per_cell(cfg_per_cell),
        .cfg_bad(bad_cfg), .irq(irq),
        .st_busy(st_busy), .st_done_set(done_set), .st_flags(st_flags),
        .cnt_frames(cnt_frames), .cnt_corners(cnt_corners), .cnt_detected(cnt_detected),
        .cnt_cycles(cnt_cycles), .cnt_size_errors(cnt_size_errors)
    );

    // SOFT_RESET empties the datapath (its control bits); the input skid, the record
    // FIFO and the output keep the stream protocol: the frame in flight is closed by an
    // ABORTED end-of-frame record behind the records already queued, and its input is
    // dropped up to TLAST (SPEC.md §6).
    // A register loaded with next cycle's value (the port's reset, SOFT_RESET's next value),
    // so that no LUT sits between it and the datapath's R pins; replicated like rst_l.
    wire soft_reset_nx;
    (* max_fanout = 400 *) reg crst = 1'b1;   // == rst_l || soft_reset
    always @(posedge clk) crst <= rst || soft_reset_nx;

    // ------------------------------------------------------------------ input
    wire [7:0] in_data;
    wire       in_valid, in_last, in_valid_nx, in_valid_take, in_valid_hold;
    wire       in_ready;
    wire       skid_s_ready;
    // SOFT_RESET with ENABLE clear (the driver's quiesce, its DMA reset next) discards the
    // beats already taken: no drop to a TLAST that a disabled core could never take
    // its reset, rst_l || (soft_reset && !ctrl_enable), a register loaded with its next value
    reg skid_rst = 1'b1;
    always @(posedge clk) skid_rst <= rst || (soft_reset_nx && !ctrl_enable_nx);
    axis_skid #(.DATA_WIDTH(8)) in_skid (
        .clk(clk), .rst(skid_rst),
        .s_axis_tdata(s_axis_tdata), .s_axis_tvalid(s_axis_tvalid && ctrl_enable),
        .s_axis_tready(skid_s_ready), .s_axis_tlast(s_axis_tlast),
        .m_axis_tdata(in_data), .m_axis_tvalid(in_valid), .m_axis_tvalid_next(in_valid_nx),
        .m_axis_tvalid_take(in_valid_take), .m_axis_tvalid_hold(in_valid_hold),
        .m_axis_tready(in_ready), .m_axis_tlast(in_last)
    );
    assign s_axis_tready = skid_s_ready && ctrl_enable;

    // ------------------------------------------------------------------ frame control
    // A sum of the parts that is not spec.rs's stops elaboration in every tool (Verilator,
    // Icarus, Yosys): the instance below names a module that does not exist.
    generate if (PIPE_LATENCY != SPEC_PIPE_LATENCY) begin : g_latency_drift
        harris_core_PIPE_LATENCY_is_not_spec_rs_PIPE_LATENCY latency_drift ();
    end endgenerate

    // ce: the control copy of the enable, now read only by the taps (co-simulation, mutation
    // harness, formal): kept, as no logic of the core reads it (the datapath has ce_dp)
    (* keep *) wire ce /*verilator public_flat_rd*/;
    wire ce_dp;  // harris_frame's register (max_fanout there: Vivado replicates it)
    wire [7:0] pix;
    wire [TAG_W-1:0] tag0;
    wire [15:0] w, h, k;
    wire [31:0] thr, thr_nms, maxc;
    wire [4:0]  g_cols, g_rows;
    wire [3:0]  g_k;
    wire        g_go;
    wire room, room_nx, fifo_not_full;
    wire r_corner, r_fin;
    wire push_corner, push_eof, rec_eof;
    wire [15:0] eof_status;
    wire [31:0] eof_cycles, emitted, frame_no;
    wire        frame_start, grid_busy, fix_set, fix_overflow;
    wire [31:0] fix_corners, fix_detected;
    harris_frame #(.TAG_W(TAG_W), .GRID(GRID)) frame (
        .clk(clk), .rst(!rst_fn),
        .ctrl_enable(ctrl_enable), .ctrl_enable_nx(ctrl_enable_nx), .soft_reset(soft_reset), .clear_counters(clear_counters),
        .bad_cfg(bad_cfg), .cfg_width(cfg_width), .cfg_height(cfg_height), .cfg_k(cfg_k),
        .cfg_threshold(cfg_threshold), .cfg_max_corners(cfg_max_corners),
        .cfg_cols(cfg_cols), .cfg_rows(cfg_rows), .cfg_per_cell(cfg_per_cell),
        .grid_busy(grid_busy),
        .in_data(in_data), .in_valid(in_valid), .in_valid_nx(in_valid_nx),
        .in_valid_take(in_valid_take), .in_valid_hold(in_valid_hold), .in_last(in_last),
        .in_ready(in_ready),
        .room(room), .room_nx(room_nx), .not_full(fifo_not_full),
        .ce(ce), .ce_dp(ce_dp), .pix(pix), .tag0(tag0),
        .w(w), .h(h), .k(k), .thr(thr), .thr_nms(thr_nms), .maxc(maxc),
        .g_cols(g_cols), .g_rows(g_rows), .g_k(g_k), .g_go(g_go),
        .r_corner(r_corner), .r_fin(r_fin),
        .push_corner(push_corner), .push_eof(push_eof), .rec_eof(rec_eof), .eof_status(eof_status),
        .eof_cycles(eof_cycles), .emitted(emitted), .frame_no(frame_no),
        .frame_start(frame_start), .fix_set(fix_set), .fix_corners(fix_corners),
        .fix_detected(fix_detected), .fix_overflow(fix_overflow),
        .st_busy(st_busy), .st_flags(st_flags), .cnt_frames(cnt_frames),
        .cnt_corners(cnt_corners), .cnt_detected(cnt_detected), .cnt_cycles(cnt_cycles),
        .cnt_size_errors(cnt_size_errors)
    );
    wire unused_k = &{1'b0, k[15:14]};

    // ------------------------------------------------------------------ datapath
    // Stage outputs are marked public for the co-simulation taps (Verilator only).
    wire signed [19:0] ix /*verilator public_flat_rd*/;
    wire signed [19:0] iy /*verilator public_flat_rd*/;
    wire [TAG_W-1:0]   tag1 /*verilator public_flat_rd*/;
    wire [TAG_W-1:0]   tag3 /*verilator public_flat_rd*/;
    wire [TAG_W-1:0]   tag4 /*verilator public_flat_rd*/;
    wire [TAG_W-1:0]   tag2, tag5;
    harris_deriv #(.MAX_WIDTH(MAX_WIDTH), .AW(AW), .TAG_W(TAG_W)) deriv (
        .clk(clk), .rst(crst), .ce(ce_dp), .pix(pix), .tag_in(tag0),
        .ix(ix), .iy(iy), .tag_out(tag1)
    );
    wire [35:0] vxx, vyy;
    wire signed [35:0] vxy;
    harris_products #(.MAX_WIDTH(MAX_WIDTH), .AW(AW), .TAG_W(TAG_W)) products (
        .clk(clk), .rst(crst), .ce(ce_dp), .ix(ix), .iy(iy), .tag_in(tag1),
        .vxx(vxx), .vyy(vyy), .vxy(vxy), .tag_out(tag2)
    );
    wire [23:0] sxx /*verilator public_flat_rd*/;
    wire [23:0] syy /*verilator public_flat_rd*/;
    wire signed [24:0] sxy /*verilator public_flat_rd*/;
    harris_smooth #(.TAG_W(TAG_W)) smooth (
        .clk(clk), .rst(crst), .ce(ce_dp), .vxx(vxx), .vyy(vyy), .vxy(vxy), .tag_in(tag2),
        .sxx(sxx), .syy(syy), .sxy(sxy), .tag_out(tag3)
    );
    wire signed [31:0] score /*verilator public_flat_rd*/;
    harris_score #(.TAG_W(TAG_W)) scorer (
        .clk(clk), .rst(crst), .ce(ce_dp), .height(h), .k(k[13:0]),
        .sxx(sxx), .syy(syy), .sxy(sxy), .tag_in(tag3),
        .score(score), .tag_out(tag4)
    );
    wire               n_corner;
    wire [15:0]        n_cx, n_cy;
    wire signed [31:0] n_score;
    wire [9*32-1:0]    n_win;
    wire [9*33-1:0]    n_wsum;
    harris_nms #(.MAX_WIDTH(MAX_WIDTH), .AW(AW), .TAG_W(TAG_W), .NMS_LOG(NMS_LOG)) nms (
        .clk(clk), .rst(crst), .ce(ce_dp), .width(w), .height(h), .threshold(thr_nms),
        .score(score), .tag_in(tag4),
        .corner(n_corner), .cx(n_cx), .cy(n_cy), .cscore(n_score),
        .win3(n_win), .win3s(n_wsum), .tag_out(tag5)
    );
    wire signed [15:0] off_x, off_y;
    harris_fit fit (
        .clk(clk), .rst(crst), .ce(ce_dp), .win(n_win), .wsum(n_wsum), .corner(n_corner && tag5[33]),
        .off_x(off_x), .off_y(off_y)
    );
    wire unused_tag = &{1'b0, tag5[31:0]};

    // ------------------------------------------------------------------ records
    wire [128:0] push_word;
    harris_recpack pack (
        .clk(clk), .rst(crst), .ce(ce_dp),
        .corner(n_corner && tag5[33]), .ctl(tag5[33:32]),
        .cx(n_cx), .cy(n_cy), .cscore(n_score), .off_x(off_x), .off_y(off_y),
        .r_corner(r_corner), .r_fin(r_fin),
        .push_eof(rec_eof), .eof_status(eof_status), .eof_cycles(eof_cycles),
        .emitted(emitted), .frame_no(frame_no), .push_word(push_word)
    );

    // ------------------------------------------------------------------ record FIFO, m_axis
    wire [128:0] head, s_head;
    wire         fifo_nonempty, pop, s_nonempty, s_pop;
    harris_recfifo #(.WIDTH(129), .DEPTH(FIFO_DEPTH)) fifo (
        .clk(clk), .rst(rst_l), .push(push_corner || push_eof), .push_word(push_word),
        .pop(pop), .head(head), .nonempty(fifo_nonempty), .not_full(fifo_not_full),
        .room(room), .room_nx(room_nx)
    );
    // The per-cell grid, a build option (GRID): without it the FIFO's head is the
    // serializer's, GRID reads 0, CAPS.GRID is 0 (the driver refuses a grid)
    generate if (GRID != 0) begin : g_grid
        // a skid word between the unit and the serializer: the unit's word is taken when
        // the skid is empty (a register), by the serializer straight or else into the
        // skid, so m_axis_tready reaches no further than the skid's valid and the FIFO's
        // pop is decided from registers; no cycle of latency is added
        wire [128:0] g_head;
        wire         g_nonempty;
        reg  [128:0] skid_word;
        reg          skid_full;
        wire         b_pop = g_nonempty && !skid_full;
        always @(posedge clk) begin
            if (!skid_full) skid_word <= g_head;
            if (rst_l) skid_full <= 1'b0;
            else       skid_full <= skid_full ? !s_pop : g_nonempty && !s_pop;
        end
        assign s_head     = skid_full ? skid_word : g_head;
        assign s_nonempty = skid_full || g_nonempty;
        harris_grid #(.XW(AW), .YW($clog2(MAX_HEIGHT))) grid (
            .clk(clk), .rst(rst_l),
            .frame_start(frame_start), .g_w(w), .g_h(h), .g_thr(thr), .g_maxc(maxc),
            .g_cols(g_cols), .g_rows(g_rows), .g_k(g_k), .g_go(g_go),
            .push_eof(push_eof), .busy(grid_busy),
            .head(head), .nonempty(fifo_nonempty), .pop(pop),
            .out_head(g_head), .out_nonempty(g_nonempty), .out_pop(b_pop), .out_take(!skid_full),
            .fix_set(fix_set), .fix_corners(fix_corners), .fix_detected(fix_detected),
            .fix_overflow(fix_overflow)
        );
    end else begin : g_no_grid
        assign s_head       = head;
        assign s_nonempty   = fifo_nonempty;
        assign pop          = s_pop;
        assign grid_busy    = 1'b0;
        assign fix_set      = 1'b0;
        assign fix_corners  = 32'd0;
        assign fix_detected = 32'd0;
        assign fix_overflow = 1'b0;
        wire unused_grid = &{1'b0, frame_start, thr, maxc, g_cols, g_rows, g_k, g_go};
    end endgenerate
    harris_serial serial (
        .clk(clk), .rst(rst_l), .head(s_head), .nonempty(s_nonempty), .pop(s_pop),
        .m_axis_tdata(m_axis_tdata), .m_axis_tkeep(m_axis_tkeep),
        .m_axis_tvalid(m_axis_tvalid), .m_axis_tready(m_axis_tready),
        .m_axis_tlast(m_axis_tlast), .done_set(done_set)
    );
endmodule

`resetall
