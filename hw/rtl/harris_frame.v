`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_frame: the frame controller of harris_core (SPEC.md §6). It takes a frame's
// geometry and settings from the registers at its first beat, issues one slot (raster
// position) per enabled cycle with its tag {live, fin, y, x}, W*H input slots (zeros after
// an early TLAST) then W+1 flush slots, the last carrying `fin`; it decides when a corner
// record and the end-of-frame record are pushed, flags short, long, bad and aborted frames,
// drops a long frame's extra beats, and keeps the frame, corner and cycle counters.
//
// The clock enable `ce` falls only when the input has no beat or the record FIFO is nearly
// full (`room`, registered there). `ce_dp` is the same enable for the datapath's pins,
// predicted: a register loaded with next cycle's ce (`ce_nx`, formed from the next values
// of the state, eof_seen, feeding, room and the input skid's valid), so that no LUT sits
// between a register and those pins.
//
// SOFT_RESET (`abort`) wins over every other update of the state, eof_seen and the flags:
// the frame in flight is closed by an ABORTED end-of-frame record, its input dropped up to
// its TLAST while ENABLE is set.
//
// Latency: a frame's first beat at the input waits one cycle for RUN (LATENCY_FRAME), and
// the frame has one flush slot more than the NMS needs, the one carrying fin (LATENCY_FIN).
module harris_frame #(
    parameter integer TAG_W = 34,    // slot tag bits: {live, fin, y[15:0], x[15:0]}
    parameter integer GRID  = 1      // 0: no grid unit (thr_nms, MAX_CORNERS as latched)
) (
    input  wire                clk,
    input  wire                rst,            // the core's registered reset

    // registers (harris_regs)
    input  wire                ctrl_enable,
    input  wire                ctrl_enable_nx, // its value next cycle
    input  wire                soft_reset,
    input  wire                clear_counters,
    input  wire                bad_cfg,        // WIDTH, HEIGHT or K out of range (registered)
    input  wire [15:0]         cfg_width,
    input  wire [15:0]         cfg_height,
    input  wire [15:0]         cfg_k,
    input  wire [31:0]         cfg_threshold,
    input  wire [31:0]         cfg_max_corners,
    input  wire                grid_busy,      // the grid unit has a frame (a register)

    // the input skid buffer's output
    input  wire [7:0]          in_data,
    input  wire                in_valid,
    input  wire                in_valid_nx,    // its valid next cycle
    input  wire                in_valid_take,  // the same if in_ready is high now
    input  wire                in_valid_hold,  // the same if in_ready is low now
    input  wire                in_last,
    output wire                in_ready,

    // the record FIFO
    input  wire                room,           // room for the records in flight (registered)
    input  wire                room_nx,        // room next cycle
    input  wire                not_full,

    // the datapath
    output wire                ce,             // a slot advances (the control logic's copy)
    (* max_fanout = 400 *) output reg ce_dp,   // the same, registered (replicated by Vivado)
    output wire [7:0]          pix,            // the slot's pixel (0 in padding and flush)
    output wire [TAG_W-1:0]    tag0,           // the slot's tag {live, fin, y, x}
    output reg  [15:0]         w,              // the frame's latched WIDTH, HEIGHT, K, THRESHOLD
    output reg  [15:0]         h,
    output reg  [15:0]         k,
    output reg  [31:0]         thr,            // THRESHOLD as latched
    output wire [31:0]         thr_nms,        // the NMS's: THRESHOLD, or /64 with the grid
    output reg  [31:0]         maxc,           // MAX_CORNERS as latched
    input  wire [4:0]          cfg_cols,       // GRID
    input  wire [4:0]          cfg_rows,
    input  wire [3:0]          cfg_per_cell,
    output reg  [4:0]          g_cols,         // GRID as latched
    output reg  [4:0]          g_rows,
    output reg  [3:0]          g_k,
    (* max_fanout = 16 *) output reg g_go,     // the frame runs with the grid (legal, COLS != 0)
    input  wire                r_corner,       // a corner leaves the fit (beside its offsets)
    input  wire                r_fin,          // the fin slot leaves the fit

    // records (harris_recpack packs them)
    output wire                push_corner,
    output wire                push_eof,
    output wire                rec_eof,        // the record to push is the end-of-frame one
    output wire [15:0]         eof_status,
    output wire [31:0]         eof_cycles,
    output reg  [31:0]         emitted,        // corner records pushed this frame
    output reg  [31:0]         frame_no,
    output wire                frame_start,    // the settings are latched now (S_IDLE)
    input  wire                fix_set,        // the grid unit sent a frame's end: its counts
    input  wire [31:0]         fix_corners,
    input  wire [31:0]         fix_detected,
    input  wire                fix_overflow,

    // status and counters (harris_regs)
    output wire                st_busy,
    output reg  [4:0]          st_flags,
    output reg  [31:0]         cnt_frames,
    output reg  [31:0]         cnt_corners,
    output reg  [31:0]         cnt_detected,
    output reg  [31:0]         cnt_cycles,
    output reg  [31:0]         cnt_size_errors
);
`include "harris_latency.vh"  // the parts' latencies (generated from spec.rs)
    // Cycles from the first beat accepted on s_axis to the first slot, plus from the
    // end-of-frame push to its last beat accepted, with no stalls (SPEC.md §6).
    localparam integer CYCLE_ADJ = LATENCY_SKID + LATENCY_FRAME + LATENCY_RECFIFO + LATENCY_SERIAL;

    initial begin
        if (TAG_W != 34) begin
            $error("harris_frame: TAG_W must be 34 (instance %m)");
            $finish;
        end
    end

    localparam [1:0] S_IDLE = 2'd0, S_RUN = 2'd1, S_BAD = 2'd2;
    reg  [1:0]  state, state_nx;
    reg  [15:0] wm1, hm1, hp1;    // w - 1, h - 1, h + 1: equality tests only on the slot path
    reg  [15:0] wm2, hm2;         // w - 2, h - 2: row_end and last_row by their next values
    reg         w_is1;            // w == 1 (a row of one slot: row_end stays)
    reg         row_end, last_row; // x == wm1, y == hm1: registers, off the ce_nx path
    reg         feeding_nx, eof_seen_nx;
    reg         feeding;          // y < h and the input has not ended early (the rest is
                                  // padding)
    wire [31:0] maxc_eff;         // MAX_CORNERS, or none with the grid (the grid unit caps)
    reg  [15:0] x, y;             // next slot
    reg         dropping, fin_issued, eof_seen;
    reg  [4:0]  fflags;           // this frame: {ABORTED, BAD, LONG, SHORT, OVERFLOW-unused}
    reg  [31:0] detected;
    reg  [31:0] cyc;              // cycles since the frame start, plus CYCLE_ADJ
    reg         overflow;         // a corner was detected but not pushed (MAX_CORNERS)

    // Registers loaded with next cycle's value of a condition (predicted), so that the
    // enables they drive leave a flip-flop: `start` (a frame's first beat in S_IDLE, the
    // load enable of its geometry and settings), `eof_pend` (S_RUN, eof_seen, the input
    // ended: the end-of-frame record waits for room), and ce_dp (== ce) for the frame's
    // own counters (hw/synth/timing.sh)
    (* max_fanout = 50 *) reg start;   // ~300 loads (the frame's settings): replicated
    reg  eof_pend, dropping_nx;
    reg  run_go;   // S_RUN && !eof_seen (slots run): predicted too
    wire src_ok     = !feeding || in_valid;
    assign ce       = run_go && src_ok && room;   // (state == S_RUN) && !eof_seen && ...
    wire take_dp    = ce_dp && feeding;   // == take (ce_dp == ce)
    wire last_pix   = row_end && last_row;
    wire drop_take  = dropping && in_valid;
    // in_ready: a register loaded with its next value (predicted, as ce_dp is), so that
    // ce_nx's state -> in_ready -> the input's next valid chain starts a LUT later
    // (hw/README.md, the grid build's timing); the formal job `slots` proves it equal to
    // its definition, in_ready_c
    reg  in_ready_r;
    assign in_ready = in_ready_r;
`ifdef FORMAL
    reg  run_feed;   // run_go && feeding
    always @(posedge clk) run_feed <= state_nx == S_RUN && !eof_seen_nx && feeding_nx;
    wire take = run_feed && in_valid && room;   // ce && feeding
    (* keep *) wire in_ready_c = take || drop_take || (state == S_BAD);
`endif

    wire fin_slot = (x == 16'd0) && (y == hp1) && !fin_issued;
    assign pix  = feeding ? in_data : 8'd0;
    assign tag0 = {!fin_issued, fin_slot, y, x};

    // ------------------------------------------------------------------ records
    // all registers: no carry chain between them and the record FIFO. overflow is
    // detected > emitted, kept as it arises (a corner not pushed, emitted at MAX_CORNERS)
    assign eof_cycles   = cyc;
    assign eof_status   = {11'd0, fflags[4:1], overflow};

    // emitted < maxc, one cycle old: corner records are >= 3 slots apart and none comes
    // in a frame's first cycles, so the compare's carry chain is off the push path
    reg  below_max;
    always @(posedge clk) below_max <= emitted < maxc_eff;
    // ce_rec_n: !ce_dp (== !ce) for the push alone, off ce_dp's 400-load net (inverted, so
    // that synthesis does not merge it into ce_dp)
    reg ce_rec_n;
    assign push_corner = !ce_rec_n && r_corner && below_max;  // from registers
    assign push_eof    = eof_pend && not_full;   // (state == S_RUN) && eof_seen && !dropping
    // the record word's select: a corner is pushed only before eof_seen (ce), the end of
    // the frame only after it, so eof_seen selects (a register, not push_eof's logic)
    // (eof_seen's inverted twin, so that the 129 selects are off eof_seen's net)
    reg rec_eof_n;
    assign rec_eof     = !rec_eof_n;
    // the counters' update, push_eof again from eof_pend's inverted twin: push_eof's own
    // net drives the FIFO's push alone (hw/synth/timing.sh)
    reg eof_pend_n;
    wire cnt_upd       = !eof_pend_n && not_full;
    // SOFT_RESET: the frame's input is still open unless its TLAST is taken this cycle
    wire in_open     = (state == S_BAD) || (state == S_RUN && (feeding || dropping));
    wire abort       = soft_reset && (state != S_IDLE) && !push_eof;
    wire abort_drop  = in_open && !(in_valid && in_last && in_ready) && ctrl_enable;

    // the control registers that ce is formed from, as next-state functions (ce_nx)
    always @(*) begin
        state_nx    = state;
        eof_seen_nx = eof_seen;
        feeding_nx  = feeding;
        dropping_nx = dropping;
        case (state)
            S_IDLE: if (start) begin   // ctrl_enable && in_valid
                feeding_nx  = 1'b1;
                eof_seen_nx = 1'b0;
                dropping_nx = 1'b0;
                state_nx    = bad_cfg ? S_BAD : S_RUN;
            end
            S_BAD: if (in_valid && in_last) begin
                eof_seen_nx = 1'b1;
                state_nx    = S_RUN;
            end
            default: begin  // S_RUN
            if (ce_dp) begin
                if (last_pix) feeding_nx = 1'b0;
                if (take_dp && in_last && !last_pix) feeding_nx = 1'b0;  // the rest is padding
                if (take_dp && !in_last && last_pix) dropping_nx = 1'b1; // a long frame
                if (r_fin) eof_seen_nx = 1'b1;
            end
                if (drop_take && in_last) dropping_nx = 1'b0;
                if (push_eof) state_nx = S_IDLE;
            end
        endcase
        if (abort) begin
            state_nx    = S_RUN;
            eof_seen_nx = 1'b1;
            dropping_nx = abort_drop;
        end
        if (rst) begin
            state_nx    = S_IDLE;
            eof_seen_nx = 1'b0;
            feeding_nx  = 1'b0;
            dropping_nx = 1'b0;
        end
    end
    // ce_nx = (state_nx == S_RUN) && !eof_seen_nx && (!feeding_nx || in_valid_nx) && room_nx
    // written out by the state it comes from (equal in every state, Yosys equiv_simple: a BAD
    // frame, an abort, the cycle setting eof_seen give no slot next), not waiting for state_nx
    // (hw/synth/timing.sh: 6.60 ns to ce_nx, 7.73 ns before; `slots` proves ce_dp == ce).
    // In S_RUN with !eof_seen, ce is src_ok && room: written so, not through ce's net.
    // The input's next valid by the cases of in_ready (its take, hold forms), not behind it.
    wire in_vnx = in_ready ? in_valid_take : in_valid_hold;   // == in_valid_nx
    // start's next value (state_nx == S_IDLE && ctrl_enable_nx && in_valid_nx), written
    // out by the state it comes from as ce_nx is: S_IDLE stays without a start, S_RUN
    // (and the unused encoding, as the case's default) leaves with push_eof (an abort
    // needs !push_eof), S_BAD never goes to S_IDLE. No frame starts while the grid unit
    // holds one (its settings are the latched ones).
    wire start_nx = ctrl_enable_nx && in_vnx && !grid_busy
        && (rst || (state == S_IDLE && !start) || (state != S_IDLE && state != S_BAD && push_eof));
    wire ce_nx = !rst && room_nx && (
        (state == S_IDLE && start && !bad_cfg && in_vnx)
        || (state == S_RUN && !eof_seen && !soft_reset && !(src_ok && room && r_fin)
            && (!feeding || (in_valid && room && (last_pix || in_last)) || in_vnx)));
    always @(posedge clk) begin
        state    <= state_nx;
        eof_seen <= eof_seen_nx;
        feeding  <= feeding_nx;
        dropping <= dropping_nx;
        ce_dp    <= ce_nx;
        ce_rec_n <= !ce_nx;
        start    <= start_nx;
        // (take, drop_take and S_BAD as they will be: S_RUN && feeding, room, in_valid, dropping
        // and the state at their next values)
        in_ready_r <= !rst && ((state_nx == S_RUN && !eof_seen_nx && feeding_nx && room_nx
                                || dropping_nx) && in_vnx || state_nx == S_BAD);
        eof_pend <= state_nx == S_RUN && eof_seen_nx && !dropping_nx;
        run_go   <= state_nx == S_RUN && !eof_seen_nx;
        eof_pend_n <= !(state_nx == S_RUN && eof_seen_nx && !dropping_nx);
        rec_eof_n <= !eof_seen_nx;
    end

    always @(posedge clk) begin
        if (rst) begin
            fin_issued <= 1'b0;
            x          <= 16'd0;
            y          <= 16'd0;
            w          <= 16'd16;
            h          <= 16'd16;
            wm1        <= 16'd15;
            hm1        <= 16'd15;
            hp1        <= 16'd17;
            wm2        <= 16'd14;
            hm2        <= 16'd14;
            w_is1      <= 1'b0;
            row_end    <= 1'b0;
            last_row   <= 1'b0;
            k          <= 16'd0;
            thr        <= 32'd0;
            maxc       <= 32'd0;
            g_go       <= 1'b0;
            frame_no   <= 32'd0;
            fflags     <= 5'd0;
            emitted    <= 32'd0;
            detected   <= 32'd0;
            cyc        <= CYCLE_ADJ;
            overflow   <= 1'b0;
        end else begin
            if (state != S_IDLE) cyc <= cyc + 32'd1;
            // start is S_IDLE's frame start, ce_dp (== ce) an S_RUN slot: the two exclude
            if (start) begin
                w          <= cfg_width;
                h          <= cfg_height;
                wm1        <= cfg_width - 16'd1;
                hm1        <= cfg_height - 16'd1;
                hp1        <= cfg_height + 16'd1;
                wm2        <= cfg_width - 16'd2;
                hm2        <= cfg_height - 16'd2;
                w_is1      <= cfg_width == 16'd1;
                row_end    <= cfg_width == 16'd1;
                last_row   <= cfg_height == 16'd1;
                k          <= cfg_k;
                thr        <= cfg_threshold;
                maxc       <= cfg_max_corners;
                g_cols     <= cfg_cols;
                g_rows     <= cfg_rows;
                g_k        <= cfg_per_cell;
                g_go       <= cfg_cols != 5'd0 && !bad_cfg;
                frame_no   <= cnt_frames;
                x          <= 16'd0;
                y          <= 16'd0;
                fin_issued <= 1'b0;
                emitted    <= 32'd0;
                detected   <= 32'd0;
                cyc        <= CYCLE_ADJ;
                overflow   <= 1'b0;
                fflags     <= bad_cfg ? 5'b01000 : 5'b00000;
            end
            if (ce_dp) begin
                if (row_end) begin
                    x        <= 16'd0;
                    y        <= y + 16'd1;
                    row_end  <= w_is1;          // x == wm1 with x = 0
                    last_row <= y == hm2;       // y + 1 == hm1
                end else begin
                    x        <= x + 16'd1;
                    row_end  <= x == wm2;       // x + 1 == wm1
                end
                if (fin_slot) fin_issued <= 1'b1;
                if (take_dp && in_last && !last_pix) begin
                    fflags[1] <= 1'b1;  // SHORT_FRAME
                end
                if (take_dp && !in_last && last_pix) begin
                    fflags[2] <= 1'b1;  // LONG_FRAME (dropping_nx)
                end
                if (r_corner) detected <= detected + 32'd1;
                if (push_corner) emitted <= emitted + 32'd1;
                if (r_corner && !below_max) overflow <= 1'b1;
            end
            if (abort) begin
                fflags[4] <= 1'b1;  // ABORTED (dropping_nx: abort_drop)
            end
        end
    end

    // counters and last-frame status, updated with the end-of-frame record
    always @(posedge clk) begin
        if (rst) begin
            st_flags        <= 5'd0;
            cnt_frames      <= 32'd0;
            cnt_corners     <= 32'd0;
            cnt_detected    <= 32'd0;
            cnt_cycles      <= 32'd0;
            cnt_size_errors <= 32'd0;
        end else begin
            if (cnt_upd) begin   // push_eof
                st_flags     <= eof_status[4:0];
                cnt_frames   <= cnt_frames + 32'd1;
                cnt_corners  <= emitted;
                cnt_detected <= detected;
                cnt_cycles   <= eof_cycles;
                if (fflags[1] || fflags[2]) cnt_size_errors <= cnt_size_errors + 32'd1;
            end
            if (fix_set) begin   // a grid frame's end, after its records (never with cnt_upd)
                st_flags[0]  <= fix_overflow;
                cnt_corners  <= fix_corners;
                cnt_detected <= fix_detected;
            end
            if (clear_counters) begin
                cnt_frames      <= 32'd0;
                cnt_size_errors <= 32'd0;
            end
        end
    end
    assign st_busy = state != S_IDLE;
    assign frame_start = start;
    // with the grid, the NMS runs at THRESHOLD/64, below every cell's threshold, and the
    // grid unit gates and caps (SPEC.md §5b): set a cycle after the latch (no score and no
    // record comes so soon), so that start's loads stay the frame's
    // (loaded every cycle: thr, maxc and g_go hold through the frame)
    generate if (GRID != 0) begin : g_grid_settings
        reg [31:0] thr_g, maxc_g;
        always @(posedge clk) begin
            thr_g  <= g_go ? {6'd0, thr[31:6]} : thr;
            maxc_g <= g_go ? 32'hFFFF_FFFF : maxc;
        end
        assign thr_nms  = thr_g;
        assign maxc_eff = maxc_g;
    end else begin : g_no_grid
        assign thr_nms  = thr;
        assign maxc_eff = maxc;
    end endgenerate
    // wm1, hm1 are what row_end, last_row stand for (the formal harness taps them)
    wire unused_flag = &{1'b0, fflags[0], wm1, hm1, in_valid_nx};  // (in_vnx is it, formed flat)
endmodule

`resetall
