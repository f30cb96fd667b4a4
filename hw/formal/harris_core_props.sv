`default_nettype none
// Properties of harris_core on its ports (hw/SPEC.md §6, §8), for any register writes and
// any input: the AXI-Lite and s_axis masters follow the AXI rules (assumed), and m_axis
// must (asserted), and the framing rules. With LIVE_BOUND > 0 and the output always
// ready, every frame ends within LIVE_BOUND cycles of its TLAST; with LIVE_FRAME > 0 (and
// fairness: input valid, output ready, ENABLE kept, every transfer ends within MAX_WIDTH * MAX_HEIGHT
// beats) every frame started gets its end-of-frame record within LIVE_FRAME cycles of its
// first beat; with QUIESCE_BOUND > 0, a SOFT_RESET written with ENABLE = 0 while the core
// is busy is followed by an end-of-frame record within QUIESCE_BOUND cycles, whatever the
// master does next. The last two use internal taps (tap_*), which only
// harris_core_live.sby drives (`connect` after flattening).
module harris_core_props #(
    // non-square (a width/height swap fails) and short legal frames (2x2 up: the covers
    // reach a legal frame's end); hw/README.md, "Formal properties"
    parameter integer MAX_WIDTH  = 32,
    parameter integer MAX_HEIGHT = 16,
    parameter integer MIN_SIZE   = 2,
    parameter integer FIFO_DEPTH = 4,
    parameter integer NMS_LOG    = 1,
    parameter integer SOFT_RESET = 0,  // 1: the master may write CONTROL.SOFT_RESET
    parameter integer LIVE_BOUND = 0,  // cycles from a TLAST accepted to its end-of-frame record
    parameter integer LIVE_FRAME = 0,  // cycles from a frame's first beat to its end-of-frame record
    parameter integer QUIESCE_BOUND = 0, // cycles from SOFT_RESET with ENABLE = 0 to a record
    parameter integer CORNER_GAP = 0,  // 3: assume the (cut) NMS output's corners 3 slots apart
    parameter integer PAY_CUT    = 0   // 1: the fit delay's output (r_corner, r_fin) is cut
                                       // (harris_core_live records): assume r_fin only after
                                       // the frame's input, cover corner and legal EOF records
) (
    `include "harris_core_ports.vh"
);
    `include "harris_core_dut.vh"
    `include "harris_regs.vh"  // the register map, generated from regs.rs

    // one reset at the start (ARESET may drop TVALID; that is not what is checked here)
    reg past_valid = 1'b0;
    always @(posedge clk) past_valid <= 1'b1;
    always @(*) assume (rst == !past_valid);

    // ---------------------------------------------------------------- the masters (assumed)
    always @(posedge clk) if (past_valid && !$past(rst)) begin
        if ($past(s_axis_tvalid && !s_axis_tready))
            assume (s_axis_tvalid && s_axis_tdata == $past(s_axis_tdata)
                    && s_axis_tlast == $past(s_axis_tlast));
        if ($past(s_axil_awvalid && !s_axil_awready))
            assume (s_axil_awvalid && s_axil_awaddr == $past(s_axil_awaddr));
        if ($past(s_axil_wvalid && !s_axil_wready))
            assume (s_axil_wvalid && s_axil_wdata == $past(s_axil_wdata)
                    && s_axil_wstrb == $past(s_axil_wstrb));
        if ($past(s_axil_arvalid && !s_axil_arready))
            assume (s_axil_arvalid && s_axil_araddr == $past(s_axil_araddr));
    end
    // CONTROL.SOFT_RESET written (the AXI-Lite slave takes address and data together)
    wire soft_reset_wr = s_axil_awvalid && s_axil_wvalid && (s_axil_awaddr & 12'hffc) == REG_CONTROL
                      && s_axil_wstrb[0] && s_axil_wdata[CONTROL_SOFT_RESET_LSB];
    always @(*) if (SOFT_RESET == 0) assume (!soft_reset_wr);

    // ---------------------------------------------------------------- m_axis (asserted)
    wire m_fire = m_axis_tvalid && m_axis_tready;
    reg  second;  // the next beat is a record's second beat
    always @(posedge clk)
        if (rst) second <= 1'b0;
        else if (m_fire) second <= !second;
    wire eof_beat = second && m_axis_tdata[63:56] == 8'hEF;  // an end-of-frame record's 2nd beat

    always @(posedge clk) if (past_valid) begin
        if ($past(rst)) assert (!m_axis_tvalid);
        else if ($past(m_axis_tvalid && !m_axis_tready)) begin
            assert (m_axis_tvalid);                                    // held until ready
            assert (m_axis_tdata == $past(m_axis_tdata));              // stable
            assert (m_axis_tlast == $past(m_axis_tlast));
        end
    end
    always @(*) if (!rst && m_axis_tvalid) begin
        assert (m_axis_tkeep == 8'hff);
        assert (m_axis_tlast == eof_beat);                             // TLAST on EOF beat 2 only
        if (second) assert (m_axis_tdata[63:56] == 8'hEF || m_axis_tdata[63:56] == 8'hC1);
    end

    // ---------------------------------------------------------------- framing
    // Input transfers against end-of-frame records delivered, in order (SPEC.md §6): a
    // transfer gets one record, after its TLAST, or one ABORTED record (status bit 4) from a
    // SOFT_RESET, which may come before that TLAST. Written with ENABLE = 1 the rest of the
    // transfer is dropped up to its TLAST: no second record, so records never outnumber
    // transfers started. Written with ENABLE = 0 (quiesce, the DMA is reset next) the beats
    // inside the core are discarded and nothing more is dropped: the open transfer counts
    // as ended there, and its later beats (after ENABLE) as a new one. A discarded transfer
    // may get no record; every check is an upper bound, so that only makes it weaker.
    wire s_fire   = s_axis_tvalid && s_axis_tready;
    // CONTROL written (the AXI-Lite slave takes address and data together)
    wire ctrl_wr  = s_axil_awvalid && s_axil_awready && s_axil_wvalid && s_axil_wready
                 && (s_axil_awaddr & 12'hffc) == REG_CONTROL && s_axil_wstrb[0];
    wire sr_taken = ctrl_wr && s_axil_wdata[CONTROL_SOFT_RESET_LSB];
    wire sr_quiet = sr_taken && !s_axil_wdata[CONTROL_ENABLE_LSB];  // with ENABLE = 0
    wire aborted  = m_axis_tdata[36];              // EOF beat 2: status bit 4 (record byte 12)
    reg        in_xfer;           // a transfer is open (a beat taken, not yet its TLAST)
    wire       xfer_open = (in_xfer || s_fire) && !(s_fire && s_axis_tlast);
    reg [7:0]  starts, tlasts, eofs, aborts, resets;
    reg [15:0] corners;   // corner records delivered since the last end-of-frame record
    reg [63:0] beat0;     // the current record's first beat
    always @(posedge clk)
        if (rst) begin
            in_xfer <= 1'b0;
            starts  <= 8'd0;
            tlasts  <= 8'd0;
            eofs    <= 8'd0;
            aborts  <= 8'd0;
            resets  <= 8'd0;
            corners <= 16'd0;
        end else begin
            if (s_fire && !in_xfer) starts <= starts + 8'd1;
            in_xfer <= xfer_open && !sr_quiet;
            tlasts  <= tlasts + {7'd0, s_fire && s_axis_tlast} + {7'd0, xfer_open && sr_quiet};
            if (sr_taken) resets <= resets + 8'd1;
            if (m_fire && !second) beat0 <= m_axis_tdata;
            if (m_fire && eof_beat) begin
                eofs    <= eofs + 8'd1;
                corners <= 16'd0;
                if (aborted) aborts <= aborts + 8'd1;
            end else if (m_fire && second) corners <= corners + 16'd1;
        end
    wire [7:0] pending = tlasts - eofs;
    always @(*) if (!rst) begin
        if (m_fire && eof_beat) begin
            assert (starts != eofs);                        // a record only for a transfer started
            if (!aborted) assert (pending != 8'd0);         // an EOF only for a transfer ended
            if (aborted) assert (resets != aborts);         // ABORTED only from a SOFT_RESET
            assert (beat0[63:32] == {16'd0, corners});      // its count: no record lost (FIFO)
        end
    end

    // bounded liveness: with the output always ready, a transfer's end-of-frame record
    // comes within LIVE_BOUND cycles of its TLAST
    reg [15:0] waited;
    always @(posedge clk)
        if (rst || pending == 8'd0 || (m_fire && eof_beat)) waited <= 16'd0;
        else waited <= waited + 16'd1;
    generate if (LIVE_BOUND > 0) begin : live
        always @(*) assume (m_axis_tready);
        always @(*) if (!rst) assert (waited < LIVE_BOUND);
    end endgenerate

    // ---------------------------------------------------------------- internal taps
    // harris_core_live.sby drives these from the flattened core (`connect -set`), as
    // Yosys 0.71 resolves no hierarchical references; other jobs leave them unused
    wire tap_ce;      // dut.ce: the datapath advances one slot
    wire tap_corner;  // dut.n_corner: the NMS output (cut to a free value there)
    wire [1:0] tap_state;  // dut.frame.state: S_IDLE = 0, else a frame is in the core
    wire tap_busy = tap_state != 2'd0;

    // harris_nms's corners are at least 3 slots apart (proved on harris_nms alone:
    // harris_nms_props.sby); with the NMS output cut to a free value, assumed here
    generate if (CORNER_GAP > 0) begin : gap
        reg [1:0] prev_c;  // corner flags of the last two slots
        always @(posedge clk)
            if (rst) prev_c <= 2'b00;
            else if (tap_ce) prev_c <= {prev_c[0], tap_corner};
        always @(*) if (!rst && tap_ce && tap_corner) assume (prev_c == 2'b00);
    end endgenerate

    // bounded liveness of a whole frame: any one frame start (picked by a free choice)
    // gets its end-of-frame record (the next one after the records owed to earlier
    // starts: one record per start, in order, without SOFT_RESET) within LIVE_FRAME cycles
    generate if (LIVE_FRAME > 0) begin : frame_live
        always @(*) assume (s_axis_tvalid && m_axis_tready);
        // and the host leaves ENABLE set (cleared, no beat is taken and the frame waits)
        always @(*) if (ctrl_wr) assume (s_axil_wdata[CONTROL_ENABLE_LSB]);
        reg [15:0] beats;  // beats of the open transfer before this one
        always @(posedge clk)
            if (rst || (s_fire && s_axis_tlast)) beats <= 16'd0;
            else if (s_fire) beats <= beats + 16'd1;
        always @(*) if (!rst && beats == MAX_WIDTH * MAX_HEIGHT - 1) assume (s_axis_tlast);
        (* anyseq *) reg pick;
        reg        watching, done;
        reg [7:0]  target;
        reg [15:0] age;
        always @(posedge clk)
            if (rst) begin
                watching <= 1'b0;
                done     <= 1'b0;
                age      <= 16'd0;
            end else begin
                if (!watching && s_fire && !in_xfer && pick) begin
                    watching <= 1'b1;
                    target   <= starts;   // this start is number `starts`: record number `starts`
                end
                if (watching && !done) age <= age + 16'd1;
                if (watching && !done && m_fire && eof_beat && eofs == target) done <= 1'b1;
            end
        always @(*) if (!rst && watching && !done) frame_ends: assert (age < LIVE_FRAME);
        always @(posedge clk) if (past_valid && !rst) begin
            frame_rec: cover (done && age > 16'd300);         // a legal 16x16 frame ends
        end
    end endgenerate

    // SOFT_RESET with ENABLE = 0 (the driver's quiesce) while a frame is in the core: its
    // ABORTED end-of-frame record comes within QUIESCE_BOUND cycles (the output ready),
    // whatever the master does after but a SOFT_RESET with ENABLE = 1 (no TLAST is needed: a
    // disabled core takes none)
    generate if (QUIESCE_BOUND > 0) begin : quiesce
        always @(*) assume (m_axis_tready);
        reg        owed;
        reg [15:0] qwait;
        always @(posedge clk)
            if (rst || (m_fire && eof_beat)) begin
                owed  <= 1'b0;
                qwait <= 16'd0;
            end else begin
                if (sr_quiet && tap_busy) owed <= 1'b1;
                if (owed) qwait <= qwait + 16'd1;
            end
        // no second SOFT_RESET with ENABLE = 1 meanwhile (that one drops to a TLAST, SPEC §6)
        always @(*) if (owed) assume (!(soft_reset_wr && s_axil_wdata[CONTROL_ENABLE_LSB]));
        always @(*) if (!rst) quiesce_ends: assert (qwait < QUIESCE_BOUND);
        always @(posedge clk) if (past_valid && !rst) begin
            quiesce_rec: cover (owed && m_fire && eof_beat && aborted);  // the record comes
        end
    end endgenerate

    // with the fit delay's output cut to free values (any corner pattern: the FIFO's
    // no-overflow holds for any, harris_core_live fifo), r_fin only once the frame's input
    // has ended (`feeding` low): its fin slot comes W + 1 slots after the last pixel (part 1,
    // `fin_fed`) and reaches r_fin 61 slots on, in the same frame (part 2). So records come
    // a few cycles after a short legal frame's input, not 61 slots later, and BMC reaches
    // corner records and legal end-of-frame records with the framing checks above
    wire       tap_feeding;  // dut.frame.feeding
    wire [1:0] tap_pay;      // dut.pack.pay[1:0]: {live, fin}
    generate if (PAY_CUT > 0) begin : pay_cut
        always @(*) if (!rst && tap_ce && tap_pay == 2'b11) assume (!tap_feeding);
        // a legal frame's end-of-frame record: no BAD, LONG, SHORT, ABORTED (status bits 4:1)
        wire legal_eof = m_fire && eof_beat && m_axis_tdata[36:33] == 4'd0;
        always @(posedge clk) if (past_valid && !rst) begin
            corner_out: cover (m_fire && second && m_axis_tdata[63:56] == 8'hC1);
            legal_end:  cover (legal_eof);
            legal_corners: cover (legal_eof && beat0[63:32] == 32'd2);  // with 2 corners counted
        end
    end endgenerate

    // ---------------------------------------------------------------- covers
    always @(posedge clk) if (past_valid && !rst) begin
        cover (m_fire && eof_beat);                                  // a frame ends
        cover (m_fire && eof_beat && eofs == 8'd1);                  // two frames end
        cover (m_axis_tvalid && !m_axis_tready && second);           // stalled mid-record
    end
endmodule
