`default_nettype none
// Properties of harris_core on its ports (hw/SPEC.md §6, §8), for any register writes and
// any input: the AXI-Lite and s_axis masters follow the AXI rules (assumed), and m_axis
// must (asserted). With FRAME_PROPS the framing rules too; with LIVE_BOUND > 0 and the
// output always ready, every frame ends within LIVE_BOUND cycles of its TLAST.
module harris_core_props #(
    parameter integer MAX_WIDTH  = 16,
    parameter integer MAX_HEIGHT = 16,
    parameter integer FIFO_DEPTH = 4,
    parameter integer NMS_LOG    = 1,
    parameter integer SOFT_RESET = 0,  // 1: the master may write CONTROL.SOFT_RESET
    parameter integer LIVE_BOUND = 0   // cycles from a TLAST accepted to its end-of-frame record
) (
    input wire        clk,
    input wire        rst,
    input wire [7:0]  s_axis_tdata,
    input wire        s_axis_tvalid,
    input wire        s_axis_tlast,
    input wire        m_axis_tready,
    input wire [11:0] s_axil_awaddr,
    input wire [2:0]  s_axil_awprot,
    input wire        s_axil_awvalid,
    input wire [31:0] s_axil_wdata,
    input wire [3:0]  s_axil_wstrb,
    input wire        s_axil_wvalid,
    input wire        s_axil_bready,
    input wire [11:0] s_axil_araddr,
    input wire [2:0]  s_axil_arprot,
    input wire        s_axil_arvalid,
    input wire        s_axil_rready
);
    wire        s_axis_tready, m_axis_tvalid, m_axis_tlast;
    wire [63:0] m_axis_tdata;
    wire [7:0]  m_axis_tkeep;
    wire        s_axil_awready, s_axil_wready, s_axil_bvalid, s_axil_arready, s_axil_rvalid;
    wire [1:0]  s_axil_bresp, s_axil_rresp;
    wire [31:0] s_axil_rdata;
    wire        irq;

    harris_core #(
        .MAX_WIDTH(MAX_WIDTH), .MAX_HEIGHT(MAX_HEIGHT), .FIFO_DEPTH(FIFO_DEPTH), .NMS_LOG(NMS_LOG)
    ) dut (
        .clk(clk), .rst(rst),
        .s_axis_tdata(s_axis_tdata), .s_axis_tvalid(s_axis_tvalid),
        .s_axis_tready(s_axis_tready), .s_axis_tlast(s_axis_tlast),
        .m_axis_tdata(m_axis_tdata), .m_axis_tkeep(m_axis_tkeep), .m_axis_tvalid(m_axis_tvalid),
        .m_axis_tready(m_axis_tready), .m_axis_tlast(m_axis_tlast),
        .s_axil_awaddr(s_axil_awaddr), .s_axil_awprot(s_axil_awprot),
        .s_axil_awvalid(s_axil_awvalid), .s_axil_awready(s_axil_awready),
        .s_axil_wdata(s_axil_wdata), .s_axil_wstrb(s_axil_wstrb), .s_axil_wvalid(s_axil_wvalid),
        .s_axil_wready(s_axil_wready), .s_axil_bresp(s_axil_bresp), .s_axil_bvalid(s_axil_bvalid),
        .s_axil_bready(s_axil_bready), .s_axil_araddr(s_axil_araddr),
        .s_axil_arprot(s_axil_arprot), .s_axil_arvalid(s_axil_arvalid),
        .s_axil_arready(s_axil_arready), .s_axil_rdata(s_axil_rdata), .s_axil_rresp(s_axil_rresp),
        .s_axil_rvalid(s_axil_rvalid), .s_axil_rready(s_axil_rready), .irq(irq)
    );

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
    wire soft_reset_wr = s_axil_awvalid && s_axil_wvalid && (s_axil_awaddr & 12'hffc) == 12'h010
                      && s_axil_wstrb[0] && s_axil_wdata[2];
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
                 && (s_axil_awaddr & 12'hffc) == 12'h010 && s_axil_wstrb[0];
    wire sr_taken = ctrl_wr && s_axil_wdata[2];
    wire sr_quiet = sr_taken && !s_axil_wdata[0];  // with ENABLE = 0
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

    // ---------------------------------------------------------------- covers
    always @(posedge clk) if (past_valid && !rst) begin
        cover (m_fire && eof_beat);                                  // a frame ends
        cover (m_fire && eof_beat && eofs == 8'd1);                  // two frames end
        cover (m_axis_tvalid && !m_axis_tready && second);           // stalled mid-record
    end
endmodule
