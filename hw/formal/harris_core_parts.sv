`default_nettype none
// Whole-frame liveness of harris_core in four parts (issue 13), each proved by
// k-induction (so for every state reachable from the power-up reset), on the core with its
// datapath's values cut (harris_core_live.sby). How they compose: hw/README.md, "Formal properties".
//   PART 1, slots: a frame's fin slot is its (W*H + W + 1)-th enabled slot (ce) after it
//     enters RUN, and no later slot of the frame is a fin slot (any input, any register
//     writes, SOFT_RESET too, any TREADY). Also ce == ce_dp (the predicted, registered copy).
//   PART 2, tags: the slot tag's control bits (live, fin) at tag0 come out at pay[1:0]
//     (r_fin = both) exactly TAG_LAT slots later, and nothing else does; the whole tag
//     ({live, fin, y, x}) at the NMS's output NMS_LAT slots later (ce_dp = 1: ce_hold
//     proves that ce = 0 changes no register of these modules, so slots stretch, no more).
//   PART 3, eof: once the frame has seen r_fin (RUN, eof_seen) and its input has ended (not
//     dropping), with TREADY high, its end-of-frame record is pushed in that cycle
//     (EOF_PUSH = 1), any one pushed record's last beat (TLAST) leaves m_axis within EOF_OUT
//     cycles of its push, and the core is IDLE after the push (any input and register
//     writes, SOFT_RESET too; the FIFO's no-overflow assumed: harris_core_live fifo).
//   PART 4, stalls: with TVALID and TREADY high and the host leaving ENABLE set (no CONTROL
//     write clearing it or setting SOFT_RESET), a running frame (RUN, not eof_seen) never
//     goes STALL cycles without an enabled slot (any corner pattern, any other writes).
// Internal signals are tap_* wires that harris_core_live.sby drives with `connect -set`
// after flattening (Yosys 0.71 resolves no hierarchical references).
module harris_core_parts #(
    // non-square (a width/height swap fails) and short legal frames (2x2 up: the covers
    // reach a legal frame's end); hw/README.md, "Formal properties"
    parameter integer MAX_WIDTH  = 32,
    parameter integer MAX_HEIGHT = 16,
    parameter integer MIN_SIZE   = 2,
    parameter integer FIFO_DEPTH = 4,
    parameter integer NMS_LOG    = 1,
    parameter integer PART       = 1,
    parameter integer EOF_PUSH   = 1,   // cycles waited for push_eof (1: pushed at once)
    parameter integer EOF_OUT    = 7,   // cycles from push_eof to its TLAST beat on m_axis
                                        // (the smallest that is inductive: 6 fails)
    parameter integer STALL      = 5    // consecutive cycles a running frame may go without ce (4 fails)
) (
    `include "harris_core_ports.vh"
);
    localparam integer FAW = $clog2(FIFO_DEPTH);
    `include "harris_regs.vh"
    `include "harris_latency.vh"  // the stages' latencies (generated from spec.rs)
    // slots from tag0 to the NMS's output, and on through the fit to pay (r_fin)
    localparam integer NMS_LAT = LATENCY_DERIV + LATENCY_PRODUCTS + LATENCY_SMOOTH
                               + LATENCY_SCORE + LATENCY_NMS;
    localparam integer TAG_LAT = NMS_LAT + LATENCY_FIT;
    `include "harris_core_dut.vh"

    // one reset at the start; after it, any input and any register writes (the AXI rules
    // are not needed: nothing here depends on a transfer's data being held)
    reg past_valid = 1'b0;
    always @(posedge clk) past_valid <= 1'b1;
    always @(*) assume (rst == !past_valid);

    // ---------------------------------------------------------------- taps
    wire [1:0]  tap_state;                 // dut.frame.state: S_IDLE 0, S_RUN 1, S_BAD 2
    wire        tap_ce, tap_eof_seen, tap_fin_issued, tap_fin_slot, tap_dropping;
    wire        tap_ce_dp, tap_feeding;
    wire        tap_in_ready, tap_in_ready_c;   // dut.in_ready (a register), its definition
    wire        tap_bad_w, tap_bad_h, tap_bad_k;  // dut.regs.bad_*: the registered range checks
    wire [15:0] tap_cfg_width, tap_cfg_height, tap_cfg_k;
    wire [15:0] tap_x, tap_y, tap_w, tap_h, tap_k, tap_wm1, tap_hm1, tap_hp1;
    wire [15:0] tap_wm2, tap_hm2;          // dut.frame.wm2, hm2: w - 2, h - 2
    wire        tap_w_is1, tap_row_end, tap_last_row;  // dut.frame: the registered compares
    wire [33:0] tap_tag0;                  // dut.tag0: {live, fin, y, x} of the slot entering
    wire [33:0] tap_tag5;                  // dut.tag5: the NMS's output tag
    wire [1:0]  tap_pay;                   // dut.pack.pay[1:0]: {live, fin} leaving the fit's delay
    wire        tap_crst;                  // dut.crst: the datapath's reset
    wire        tap_push_eof, tap_pop;
    wire [FAW:0] tap_fifo_count;
    wire        tap_hi_valid, tap_out_valid, tap_out_last, tap_hi_last, tap_head_eof;
    wire        tap_mem_eof0, tap_mem_eof1, tap_mem_eof2, tap_mem_eof3;  // bit 128 (end-of-frame)
    wire [3:0]  tap_mem_eof = {tap_mem_eof3, tap_mem_eof2, tap_mem_eof1, tap_mem_eof0};  // of the 4 words
    wire [FAW-1:0] tap_rd_ptr, tap_wr_ptr;
    wire        tap_push;
    wire        tap_ctrl_enable, tap_reg_wr, tap_reg_wstrb0;
    wire [11:0] tap_reg_waddr;
    wire [31:0] tap_reg_wdata;

    localparam [1:0] S_IDLE = 2'd0, S_RUN = 2'd1, S_BAD = 2'd2;

    generate if (PART == 1) begin : slots
        // enabled slots since the frame entered RUN (0 while IDLE)
        reg [15:0] slot;
        always @(posedge clk)
            if (rst || tap_state == S_IDLE) slot <= 16'd0;
            else if (tap_ce) slot <= slot + 16'd1;
        wire frame = !rst && tap_state == S_RUN && !tap_eof_seen;  // a frame's slots run
        always @(*) if (!rst) begin
            ce_copy: assert (tap_ce_dp == tap_ce);   // the datapath's enable is the control's
            in_ready_copy: assert (tap_in_ready == tap_in_ready_c);   // predicted in_ready
            // the registered range check agrees with the registers it checks (what geom needs)
            cfg_w: assert (tap_bad_w == (tap_cfg_width < MIN_SIZE || tap_cfg_width > MAX_WIDTH));
            cfg_h: assert (tap_bad_h == (tap_cfg_height < MIN_SIZE || tap_cfg_height > MAX_HEIGHT));
            cfg_k: assert (tap_bad_k == (tap_cfg_k > 16'd16383));
        end
        // a BAD frame (latched geometry and K kept) had an illegal configuration: so a legal
        // one, non-square too, runs (W and H swapped in the check fails here or at `geom`)
        always @(*) if (!rst && tap_state == S_BAD) bad_only: assert (
            !(tap_w >= MIN_SIZE && tap_w <= MAX_WIDTH && tap_h >= MIN_SIZE && tap_h <= MAX_HEIGHT
              && tap_k <= 16'd16383));
        always @(*) if (frame) begin
            // the geometry latched at entry: legal, and the precomputed bounds agree
            geom: assert (tap_w >= MIN_SIZE && tap_w <= MAX_WIDTH && tap_h >= MIN_SIZE && tap_h <= MAX_HEIGHT
                          && tap_wm1 == tap_w - 16'd1 && tap_hm1 == tap_h - 16'd1
                          && tap_hp1 == tap_h + 16'd1);
            // helpers: the frame's registered compares are the compares they stand for
            geom2: assert (tap_wm2 == tap_w - 16'd2 && tap_hm2 == tap_h - 16'd2
                           && tap_w_is1 == (tap_w == 16'd1));
            row_end: assert (tap_row_end == (tap_x == tap_wm1) && tap_last_row == (tap_y == tap_hm1));
            col: assert (tap_x <= tap_wm1);
            if (tap_feeding) feed_rows: assert (tap_y < tap_h);  // helper: input only in rows < H
            if (!tap_fin_issued) begin
                // the slot counter is the raster position, up to the fin slot (x 0, row h + 1)
                raster: assert (slot == tap_y * tap_w + tap_x);
                rows:   assert (tap_y < tap_hp1 || (tap_y == tap_hp1 && tap_x == 16'd0));
                // bounded liveness in slots: the fin slot is never passed
                fin_by: assert (slot <= tap_h * tap_w + tap_w);
            end
            // the fin slot is slot W*H + W, the (W*H + W + 1)-th; after it none (live = 0)
            if (tap_ce && tap_fin_slot) fin_at: assert (slot == tap_h * tap_w + tap_w);
            // and the frame's input has ended (harris_core_live records assumes this of r_fin)
            if (tap_fin_slot) fin_fed: assert (!tap_feeding);
            if (tap_fin_issued) one_fin: assert (!tap_fin_slot);
        end
        always @(posedge clk) if (past_valid && !rst) begin
            // a row ends (the fin slot itself is 272 slots in: BMC that deep does not finish)
            row_cover: cover (frame && tap_ce && tap_x == tap_wm1 && slot == tap_w - 16'd1);
        end
    end endgenerate

    generate if (PART == 2) begin : tags
        // ce_dp and tag0 are cut to free values (harris_core_live.sby); ce_dp held at 1
        always @(*) if (!rst) assume (tap_ce);
        reg [1:0]  shadow [0:TAG_LAT-1];  // the reference: TAG_LAT slots of {live, fin}
        reg [31:0] xy [0:NMS_LAT-1];      // and NMS_LAT slots of the {y, x} tag (no reset:
        reg [7:0]  filled;                // compared once NMS_LAT slots in)
        integer i;
        always @(posedge clk)
            if (tap_crst) begin
                for (i = 0; i < TAG_LAT; i = i + 1) shadow[i] <= 2'b00;
            end else begin
                shadow[0] <= tap_tag0[33:32];
                for (i = 1; i < TAG_LAT; i = i + 1) shadow[i] <= shadow[i-1];
            end
        always @(posedge clk) begin
            xy[0] <= tap_tag0[31:0];
            for (i = 1; i < NMS_LAT; i = i + 1) xy[i] <= xy[i-1];
            if (rst) filled <= 8'd0;
            else if (filled < NMS_LAT) filled <= filled + 8'd1;
        end
        always @(*) if (!rst) begin
            tag_lat: assert (tap_pay == shadow[TAG_LAT-1]);
            // the NMS's output tag (from which it forms the corner's cx, cy): the slot's own
            // tag, NMS_LAT slots on; {y, x} for a live slot (a datapath reset clears each
            // stage's last register: the slots then in flight are not live)
            nms_ctl: assert (tap_tag5[33:32] == shadow[NMS_LAT-1]);
            if (filled == NMS_LAT && tap_tag5[33]) nms_xy: assert (tap_tag5[31:0] == xy[NMS_LAT-1]);
        end
        always @(posedge clk) if (past_valid && !rst) begin
            tag_cover: cover (tap_pay == 2'b11);   // a fin (r_fin) comes out
        end
    end endgenerate

    generate if (PART == 3) begin : eof
        initial if (FIFO_DEPTH != 4) begin
            $error("harris_core_parts: PART 3 taps the 4 words of FIFO_DEPTH = 4");
            $finish;
        end
        always @(*) assume (m_axis_tready);
        // cycles the frame has waited for its push (RUN, eof_seen, input ended)
        reg [7:0] pwait;
        always @(posedge clk)
            if (rst || !(tap_state == S_RUN && tap_eof_seen && !tap_dropping) || tap_push_eof)
                pwait <= 8'd0;
            else pwait <= pwait + 8'd1;
        // any one pushed record (a free choice: so every push, as none before need be
        // picked) is followed: the FIFO words ahead of it, then its own two beats
        (* anyseq *) reg pick;
        reg        track;
        reg [FAW:0] ahead;   // FIFO words before it
        reg        in_out;   // popped: in the output stage
        reg [7:0]  owait;
        wire at_head = track && !in_out && ahead == 0;
        always @(posedge clk)
            if (rst) begin
                track <= 1'b0;
                in_out <= 1'b0;
                owait <= 8'd0;
            end else if (!track) begin
                if (tap_push_eof && pick) begin
                    track  <= 1'b1;
                    ahead  <= tap_fifo_count - {{FAW{1'b0}}, tap_pop};
                    in_out <= 1'b0;
                    owait  <= 8'd0;
                end
            end else begin
                owait <= owait + 8'd1;
                if (!in_out && tap_pop) begin
                    if (ahead == 0) in_out <= 1'b1;
                    else ahead <= ahead - 1'b1;
                end
                if (in_out && m_axis_tvalid && m_axis_tlast) track <= 1'b0;  // delivered
            end
        // the FIFO never overflows: proved by harris_core_live fifo, assumed here
        always @(*) if (!rst) assume (!(tap_push && !tap_pop && tap_fifo_count == FIFO_DEPTH));
        always @(*) if (!rst) begin
            // helpers (proved here too): the FIFO's count (as harris_core_live fifo), the
            // output stage's pair, the followed record's place
            count_ok: assert (tap_fifo_count <= FIFO_DEPTH);
            hi_out:   assert (!tap_hi_valid || (tap_out_valid && !tap_out_last));
            ptrs:     assert (tap_wr_ptr == tap_rd_ptr + tap_fifo_count[FAW-1:0]);
            if (track && !in_out) place: assert (ahead < tap_fifo_count);
            if (at_head) head_eof: assert (tap_head_eof);
            if (track && !in_out) tracked_eof: assert (tap_mem_eof[tap_rd_ptr + ahead[FAW-1:0]]);
            if (track && in_out) out_eof: assert (tap_hi_valid ? tap_hi_last
                                                               : (tap_out_valid && tap_out_last));
            push_by: assert (pwait < EOF_PUSH);
            out_by:  assert (!track || owait < EOF_OUT);
        end
        // one record per frame: the push ends RUN (a new frame needs a new first beat)
        always @(posedge clk) if (past_valid && !rst && !$past(rst))
            if ($past(tap_push_eof)) idle_after: assert (tap_state == S_IDLE);
        always @(posedge clk) if (past_valid && !rst) begin
            push_cover: cover (tap_push_eof);                           // an EOF is pushed
            out_cover:  cover (track && in_out && m_axis_tlast);        // and delivered
        end
    end endgenerate

    generate if (PART == 4) begin : stalls
        always @(*) assume (s_axis_tvalid && m_axis_tready);
        // the host keeps ENABLE and writes no SOFT_RESET (on the register file's write port)
        always @(*) if (!rst && tap_reg_wr && (tap_reg_waddr & 12'hffc) == REG_CONTROL && tap_reg_wstrb0)
            assume (tap_reg_wdata[CONTROL_ENABLE_LSB] && !tap_reg_wdata[CONTROL_SOFT_RESET_LSB]);
        wire frame = !rst && tap_state == S_RUN && !tap_eof_seen;
        reg [7:0] stall;
        always @(posedge clk)
            if (rst || !frame || tap_ce) stall <= 8'd0;
            else stall <= stall + 8'd1;
        always @(*) if (!rst) begin
            enabled:  assert (tap_state == S_IDLE || tap_ctrl_enable);   // helper
            count_ok: assert (tap_fifo_count <= FIFO_DEPTH);              // helper
            hi_out:   assert (!tap_hi_valid || tap_out_valid);            // helper
            stall_by: assert (stall < STALL);
        end
        always @(posedge clk) if (past_valid && !rst) begin
            run_cover: cover (frame && tap_ce && $past(frame && tap_ce));  // a frame runs
        end
    end endgenerate
endmodule
