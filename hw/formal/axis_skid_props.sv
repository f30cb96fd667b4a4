`default_nettype none
// Properties of axis_skid (hw/rtl/axis_skid.v) on its ports: the upstream master follows
// the AXI4-Stream rules (assumed), so the skid's own master port must too (asserted), and
// what comes out is exactly what went in, in order, none lost or repeated (a reference
// queue of two beats).
module axis_skid_props #(parameter integer DATA_WIDTH = 4) (
    input wire                  clk,
    input wire                  rst,
    input wire [DATA_WIDTH-1:0] s_tdata,
    input wire                  s_tvalid,
    input wire                  s_tlast,
    input wire                  m_tready
);
    wire                  s_tready, m_tvalid, m_tlast;
    wire [DATA_WIDTH-1:0] m_tdata;
    axis_skid #(.DATA_WIDTH(DATA_WIDTH)) dut (
        .clk(clk), .rst(rst),
        .s_axis_tdata(s_tdata), .s_axis_tvalid(s_tvalid), .s_axis_tready(s_tready),
        .s_axis_tlast(s_tlast),
        .m_axis_tdata(m_tdata), .m_axis_tvalid(m_tvalid), .m_axis_tready(m_tready),
        .m_axis_tlast(m_tlast)
    );

    reg past_valid = 1'b0;
    always @(posedge clk) past_valid <= 1'b1;
    always @(*) if (!past_valid) assume (rst);

    wire s_fire = s_tvalid && s_tready;
    wire m_fire = m_tvalid && m_tready;

    // upstream: valid held until ready, payload stable meanwhile
    always @(posedge clk) if (past_valid && !$past(rst) && $past(s_tvalid && !s_tready)) begin
        assume (s_tvalid);
        assume (s_tdata == $past(s_tdata) && s_tlast == $past(s_tlast));
    end

    // our master port: the same rules, asserted; nothing valid out of reset
    always @(posedge clk) if (past_valid) begin
        if ($past(rst)) assert (!m_tvalid);
        else if ($past(m_tvalid && !m_tready)) begin
            assert (m_tvalid);
            assert (m_tdata == $past(m_tdata) && m_tlast == $past(m_tlast));
        end
    end

    // reference queue: beats accepted and not yet delivered, oldest in q0
    reg [DATA_WIDTH:0] q0, q1;
    reg [1:0]          n;
    always @(posedge clk) begin
        if (rst) n <= 2'd0;
        else begin
            case ({s_fire, m_fire})
                2'b10: begin
                    if (n == 2'd0) q0 <= {s_tlast, s_tdata}; else q1 <= {s_tlast, s_tdata};
                    n <= n + 2'd1;
                end
                2'b01: begin q0 <= q1; n <= n - 2'd1; end
                2'b11: begin
                    if (n == 2'd1) q0 <= {s_tlast, s_tdata};
                    else begin q0 <= q1; q1 <= {s_tlast, s_tdata}; end
                end
                default: ;
            endcase
        end
    end
    always @(*) if (past_valid && !rst) begin
        assert (n <= 2'd2);                               // two entries, never more
        assert (m_tvalid == (n != 2'd0));                 // a beat out iff one is held

        if (n == 2'd2) assert (!s_tready);                // full: refuse the next
        if (m_tvalid) assert ({m_tlast, m_tdata} == q0);  // in order, unchanged
    end

    // covers: full throughput, a full buffer drained
    reg [2:0] streak;
    always @(posedge clk) streak <= (rst || !(s_fire && m_fire)) ? 3'd0 : streak + {2'd0, streak != 3'd7};
    always @(posedge clk) if (past_valid && !rst) begin
        cover (streak == 3'd4);
        cover (n == 2'd2 && m_fire);
    end
endmodule
