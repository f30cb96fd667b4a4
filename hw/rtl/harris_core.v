`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_core: one Harris corner core (hw/SPEC.md), one pixel per clock.
//
//   s_axis (8-bit pixels) -> skid -> frame control -> derivatives (7x7, factored)
//     -> G, products -> smoothing (5x5, factored) -> score -> threshold + 5x5 NMS
//     -> sub-pixel fit (pipelined divider) -> record packer -> FIFO -> 2 beats/record
//     -> m_axis (64-bit records)
//   s_axil -> axil_slave -> harris_regs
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
    parameter integer MIN_SIZE    = 16     // smallest legal WIDTH, HEIGHT (SPEC: 16); formal
                                           // builds only set it lower (short legal frames)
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
    localparam [31:0] CAPS_VALUE = DERIV_SIZE | (SMOOTH_SIZE << 8) | (NMS_SIZE << 16)
                                 | (8 << 24) | (NMS_LOG << 28);
    localparam [31:0] MAX_SIZE_VALUE = MAX_WIDTH | (MAX_HEIGHT << 16);
    // Cycles from the first beat accepted on s_axis to the first slot, plus from the
    // end-of-frame push to its last beat accepted, with no stalls (SPEC.md §6).
    localparam integer CYCLE_ADJ = 6;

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

    // ------------------------------------------------------------------ registers
    wire        reg_wr, reg_rd;
    wire [11:0] reg_waddr, reg_raddr;
    wire [31:0] reg_wdata, reg_rdata;
    wire [3:0]  reg_wstrb;
    wire        ctrl_enable, ctrl_irq_en, soft_reset, clear_counters;
    wire [15:0] cfg_width, cfg_height, cfg_k;
    wire [31:0] cfg_threshold, cfg_max_corners;
    reg  [4:0]  st_flags;
    reg  [31:0] cnt_frames, cnt_corners, cnt_detected, cnt_cycles, cnt_size_errors;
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
        .reg_rd(reg_rd), .reg_raddr(reg_raddr), .reg_rdata(reg_rdata)
    );
    wire unused_rd = &{1'b0, reg_rd, ctrl_irq_en};  // irq is formed in harris_regs

    harris_regs #(.CAPS_VALUE(CAPS_VALUE), .MAX_SIZE_VALUE(MAX_SIZE_VALUE), .MIN_SIZE(MIN_SIZE)) regs (
        .clk(clk), .rst(rst_l),
        .reg_wr(reg_wr), .reg_waddr(reg_waddr), .reg_wdata(reg_wdata), .reg_wstrb(reg_wstrb),
        .reg_raddr(reg_raddr), .reg_rdata(reg_rdata),
        .ctrl_enable(ctrl_enable), .ctrl_irq_en(ctrl_irq_en),
        .soft_reset(soft_reset), .clear_counters(clear_counters),
        .cfg_width(cfg_width), .cfg_height(cfg_height), .cfg_threshold(cfg_threshold),
        .cfg_k(cfg_k), .cfg_max_corners(cfg_max_corners), .cfg_bad(bad_cfg), .irq(irq),
        .st_busy(st_busy), .st_done_set(done_set), .st_flags(st_flags),
        .cnt_frames(cnt_frames), .cnt_corners(cnt_corners), .cnt_detected(cnt_detected),
        .cnt_cycles(cnt_cycles), .cnt_size_errors(cnt_size_errors)
    );

    // SOFT_RESET empties the datapath (its control bits); the input skid, the record
    // FIFO and the output keep the stream protocol: the frame in flight is closed by an
    // ABORTED end-of-frame record behind the records already queued, and its input is
    // dropped up to TLAST (SPEC.md §6).
    wire crst = rst_l || soft_reset;

    // ------------------------------------------------------------------ input
    wire [7:0] in_data;
    wire       in_valid, in_last, in_valid_nx;
    wire       in_ready;
    wire       skid_s_ready;
    // SOFT_RESET with ENABLE clear (the driver's quiesce, its DMA reset next) discards the
    // beats already taken: no drop to a TLAST that a disabled core could never take
    axis_skid #(.DATA_WIDTH(8)) in_skid (
        .clk(clk), .rst(rst_l || (soft_reset && !ctrl_enable)),
        .s_axis_tdata(s_axis_tdata), .s_axis_tvalid(s_axis_tvalid && ctrl_enable),
        .s_axis_tready(skid_s_ready), .s_axis_tlast(s_axis_tlast),
        .m_axis_tdata(in_data), .m_axis_tvalid(in_valid), .m_axis_tvalid_next(in_valid_nx),
        .m_axis_tready(in_ready), .m_axis_tlast(in_last)
    );
    assign s_axis_tready = skid_s_ready && ctrl_enable;

    // ------------------------------------------------------------------ frame control
    localparam [1:0] S_IDLE = 2'd0, S_RUN = 2'd1, S_BAD = 2'd2;
    reg  [1:0]  state, state_nx;
    reg  [15:0] w, h, k;
    reg  [15:0] wm1, hm1, hp1;    // w - 1, h - 1, h + 1: equality tests only on the slot path
    reg         feeding_nx, eof_seen_nx;
    reg         feeding, room;    // y < h and the input has not ended early (the rest is
                                  // padding); the FIFO has room (registered, so that ce is
                                  // one LUT from registers)
    reg  [31:0] thr, maxc, frame_no;
    reg  [15:0] x, y;             // next slot
    reg         dropping, fin_issued, eof_seen;
    reg  [4:0]  fflags;           // this frame: {ABORTED, BAD, LONG, SHORT, OVERFLOW-unused}
    reg  [31:0] emitted, detected, cyc;
    reg  [FAW:0] fifo_count;

    localparam [FAW:0] FIFO_FULL = FIFO_DEPTH[FAW:0];
    // room: one cycle old, so one fewer free entry (only output backpressure notices)
    localparam integer FIFO_ROOM_I = FIFO_DEPTH - 3;
    localparam [FAW:0] FIFO_ROOM = FIFO_ROOM_I[FAW:0];
    wire src_ok     = !feeding || in_valid;
    wire ce /*verilator public_flat_rd*/;
    assign ce       = (state == S_RUN) && !eof_seen && src_ok && room;
    // The same enable for the datapath's ~6,500 CE/EN/WE pins, predicted: a register loaded
    // with next cycle's ce (ce_nx, from the control registers' next values), so that no LUT
    // sits between a register and those pins. Vivado replicates it to loads of at most
    // max_fanout each (Yosys merges identical registers, so copies are Vivado's to make;
    // hw/synth/xc7_sta.py costs the net as replicated). The control logic keeps its own ce.
    (* max_fanout = 400 *) reg ce_dp;
    wire take       = ce && feeding;
    wire row_end    = x == wm1;
    wire last_pix   = row_end && (y == hm1);
    wire drop_take  = dropping && in_valid;
    assign in_ready = take || drop_take || (state == S_BAD);

    wire fin_slot = (x == 16'd0) && (y == hp1) && !fin_issued;
    wire [7:0] pix = feeding ? in_data : 8'd0;
    wire [TAG_W-1:0] tag0 = {!fin_issued, fin_slot, y, x};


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
    harris_nms #(.MAX_WIDTH(MAX_WIDTH), .AW(AW), .TAG_W(TAG_W), .NMS_LOG(NMS_LOG)) nms (
        .clk(clk), .rst(crst), .ce(ce_dp), .width(w), .height(h), .threshold(thr),
        .score(score), .tag_in(tag4),
        .corner(n_corner), .cx(n_cx), .cy(n_cy), .cscore(n_score),
        .win3(n_win), .tag_out(tag5)
    );
    wire signed [15:0] off_x, off_y;
    harris_fit fit (
        .clk(clk), .rst(crst), .ce(ce_dp), .win(n_win), .corner(n_corner && tag5[33]),
        .off_x(off_x), .off_y(off_y)
    );
    localparam integer FIT_LATENCY = 23;  // harris_fit's stages
    localparam integer PAY_W = 1 + 16 + 16 + 32 + 2;
    wire [PAY_W-1:0] pay;
    // the control bits (corner, fin, live) reset; the record fields in shift registers
    pipe_delay #(.WIDTH(3), .DEPTH(FIT_LATENCY)) pay_c (
        .clk(clk), .rst(crst), .ce(ce_dp),
        .din({n_corner && tag5[33], tag5[33:32]}), .dout({pay[PAY_W-1], pay[1:0]})
    );
    pipe_shift #(.WIDTH(PAY_W-3), .DEPTH(FIT_LATENCY)) pay_d (
        .clk(clk), .ce(ce_dp), .din({n_cx, n_cy, n_score}), .dout(pay[PAY_W-2:2])
    );
    wire        r_corner = pay[PAY_W-1];
    wire [15:0] r_cx     = pay[PAY_W-2 -: 16];
    wire [15:0] r_cy     = pay[PAY_W-18 -: 16];
    wire [31:0] r_score  = pay[33:2];
    wire        r_fin    = pay[0] && pay[1];
    wire unused_tag = &{1'b0, tag5[31:0]};

    // ------------------------------------------------------------------ records
    wire [127:0] corner_rec = {8'hC1, 24'd0, r_score, off_y, off_x, r_cy, r_cx};
    wire [31:0]  eof_cycles = cyc + CYCLE_ADJ;
    wire         overflow   = detected > emitted;
    wire [15:0]  eof_status = {11'd0, fflags[4:1], overflow};
    wire [127:0] eof_rec    = {8'hEF, 8'd1, eof_status, eof_cycles, emitted, frame_no};

    // emitted < maxc, one cycle old: corner records are >= 3 slots apart and none comes
    // in a frame's first cycles, so the compare's carry chain is off the push path
    reg  below_max;
    always @(posedge clk) below_max <= emitted < maxc;
    wire push_corner = ce && r_corner && below_max;
    wire push_eof    = (state == S_RUN) && eof_seen && !dropping && (fifo_count < FIFO_FULL);
    // SOFT_RESET: the frame's input is still open unless its TLAST is taken this cycle
    wire in_open     = (state == S_BAD) || (state == S_RUN && (feeding || dropping));
    wire abort       = soft_reset && (state != S_IDLE) && !push_eof;
    wire abort_drop  = in_open && !(in_valid && in_last && in_ready) && ctrl_enable;

    // the control registers that ce is formed from, as next-state functions (ce_nx)
    always @(*) begin
        state_nx    = state;
        eof_seen_nx = eof_seen;
        feeding_nx  = feeding;
        case (state)
            S_IDLE: if (ctrl_enable && in_valid) begin
                feeding_nx  = 1'b1;
                eof_seen_nx = 1'b0;
                state_nx    = bad_cfg ? S_BAD : S_RUN;
            end
            S_BAD: if (in_valid && in_last) begin
                eof_seen_nx = 1'b1;
                state_nx    = S_RUN;
            end
            default: begin  // S_RUN
                if (ce) begin
                    if (row_end && y == hm1) feeding_nx = 1'b0;
                    if (take && in_last && !last_pix) feeding_nx = 1'b0;  // the rest is padding
                    if (r_fin) eof_seen_nx = 1'b1;
                end
                if (push_eof) state_nx = S_IDLE;
            end
        endcase
        if (abort) begin
            state_nx    = S_RUN;
            eof_seen_nx = 1'b1;
        end
        if (rst_l) begin
            state_nx    = S_IDLE;
            eof_seen_nx = 1'b0;
            feeding_nx  = 1'b0;
        end
    end
    wire room_nx = rst_l || (fifo_count <= FIFO_ROOM);
    wire ce_nx   = (state_nx == S_RUN) && !eof_seen_nx && (!feeding_nx || in_valid_nx) && room_nx;
    always @(posedge clk) begin
        state    <= state_nx;
        eof_seen <= eof_seen_nx;
        feeding  <= feeding_nx;
        ce_dp    <= ce_nx;
    end

    always @(posedge clk) begin
        if (rst_l) begin
                dropping   <= 1'b0;
            fin_issued <= 1'b0;
            x          <= 16'd0;
            y          <= 16'd0;
            w          <= 16'd16;
            h          <= 16'd16;
            wm1        <= 16'd15;
            hm1        <= 16'd15;
            hp1        <= 16'd17;
            k          <= 16'd0;
            thr        <= 32'd0;
            maxc       <= 32'd0;
            frame_no   <= 32'd0;
            fflags     <= 5'd0;
            emitted    <= 32'd0;
            detected   <= 32'd0;
            cyc        <= 32'd0;
        end else begin
            if (state != S_IDLE) cyc <= cyc + 32'd1;
            case (state)
                S_IDLE: if (ctrl_enable && in_valid) begin
                    w          <= cfg_width;
                    h          <= cfg_height;
                    wm1        <= cfg_width - 16'd1;
                    hm1        <= cfg_height - 16'd1;
                    hp1        <= cfg_height + 16'd1;
                    k          <= cfg_k;
                    thr        <= cfg_threshold;
                    maxc       <= cfg_max_corners;
                    frame_no   <= cnt_frames;
                    x          <= 16'd0;
                    y          <= 16'd0;
                                dropping   <= 1'b0;
                    fin_issued <= 1'b0;
                    emitted    <= 32'd0;
                    detected   <= 32'd0;
                    cyc        <= 32'd0;
                    fflags     <= bad_cfg ? 5'b01000 : 5'b00000;
                end
                S_BAD: begin end  // waits for TLAST (state_nx)
                default: begin  // S_RUN
                    if (ce) begin
                        if (row_end) begin
                            x <= 16'd0;
                            y <= y + 16'd1;
                        end else begin
                            x <= x + 16'd1;
                        end
                        if (fin_slot) fin_issued <= 1'b1;
                        if (take && in_last && !last_pix) begin
                            fflags[1] <= 1'b1;  // SHORT_FRAME
                        end
                        if (take && !in_last && last_pix) begin
                            dropping  <= 1'b1;
                            fflags[2] <= 1'b1;  // LONG_FRAME
                        end
                        if (r_corner) detected <= detected + 32'd1;
                        if (push_corner) emitted <= emitted + 32'd1;
                    end
                    if (drop_take && in_last) dropping <= 1'b0;
                end
            endcase
            if (abort) begin
                dropping  <= abort_drop;
                fflags[4] <= 1'b1;  // ABORTED
            end
        end
    end

    // counters and last-frame status, updated with the end-of-frame record
    always @(posedge clk) begin
        if (rst_l) begin
            st_flags        <= 5'd0;
            cnt_frames      <= 32'd0;
            cnt_corners     <= 32'd0;
            cnt_detected    <= 32'd0;
            cnt_cycles      <= 32'd0;
            cnt_size_errors <= 32'd0;
        end else begin
            if (push_eof) begin
                st_flags     <= eof_status[4:0];
                cnt_frames   <= cnt_frames + 32'd1;
                cnt_corners  <= emitted;
                cnt_detected <= detected;
                cnt_cycles   <= eof_cycles;
                if (fflags[1] || fflags[2]) cnt_size_errors <= cnt_size_errors + 32'd1;
            end
            if (clear_counters) begin
                cnt_frames      <= 32'd0;
                cnt_size_errors <= 32'd0;
            end
        end
    end
    assign st_busy = state != S_IDLE;
    wire unused_k = &{1'b0, k[15:14], fflags[0]};

    // ------------------------------------------------------------------ record FIFO
    reg  [128:0] fifo_mem [0:FIFO_DEPTH-1];
    reg  [FAW-1:0] wr_ptr, rd_ptr;
    wire push = push_corner || push_eof;
    wire [128:0] push_word = push_eof ? {1'b1, eof_rec} : {1'b0, corner_rec};
    wire [128:0] head = fifo_mem[rd_ptr];
    wire [FAW:0] fifo_inc = fifo_count + 1'b1;
    wire [FAW:0] fifo_dec = fifo_count - 1'b1;

    reg         out_valid, out_last, hi_valid, hi_last;
    reg  [63:0] out_data, hi_data;
    wire out_free = !out_valid || m_axis_tready;
    wire pop = out_free && !hi_valid && (fifo_count != 0);

    always @(posedge clk) begin
        if (push) fifo_mem[wr_ptr] <= push_word;
    end
    always @(posedge clk) begin
        if (rst_l) begin
            wr_ptr     <= {FAW{1'b0}};
            rd_ptr     <= {FAW{1'b0}};
            fifo_count <= {(FAW+1){1'b0}};
            room       <= 1'b1;
            out_valid  <= 1'b0;
            hi_valid   <= 1'b0;
        end else begin
            if (push) wr_ptr <= wr_ptr + 1'b1;
            if (pop) rd_ptr <= rd_ptr + 1'b1;
            // count +- 1 are formed from the register, so that push and pop only select
            if (push && !pop) fifo_count <= fifo_inc;
            if (pop && !push) fifo_count <= fifo_dec;
            room       <= fifo_count <= FIFO_ROOM;
            if (out_free) begin
                if (hi_valid) begin
                    out_data  <= hi_data;
                    out_last  <= hi_last;
                    out_valid <= 1'b1;
                    hi_valid  <= 1'b0;
                end else if (fifo_count != 0) begin
                    out_data  <= head[63:0];
                    out_last  <= 1'b0;
                    out_valid <= 1'b1;
                    hi_data   <= head[127:64];
                    hi_last   <= head[128];
                    hi_valid  <= 1'b1;
                end else begin
                    out_valid <= 1'b0;
                end
            end
        end
    end

    assign m_axis_tdata  = out_data;
    assign m_axis_tkeep  = 8'hff;
    assign m_axis_tvalid = out_valid;
    assign m_axis_tlast  = out_last;
    assign done_set      = out_valid && m_axis_tready && out_last;
endmodule

`resetall
