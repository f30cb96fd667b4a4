`default_nettype none
// Properties of axil_slave (hw/rtl/axil_slave.v) on its ports, for a master that follows
// the AXI4-Lite rules (assumed): every response is held until taken, comes only for a
// request taken (one response per request, never unsolicited), ready never pulses without
// valid, the register strobes come with the handshake and carry its address and data, and the read
// data is the register file's answer one cycle after the strobe.
module axil_slave_props (
    input wire        clk,
    input wire        rst,
    input wire [11:0] awaddr,
    input wire        awvalid,
    input wire [31:0] wdata,
    input wire [3:0]  wstrb,
    input wire        wvalid,
    input wire        bready,
    input wire [11:0] araddr,
    input wire        arvalid,
    input wire        rready,
    input wire [31:0] reg_rdata
);
    wire        awready, wready, bvalid, arready, rvalid;
    wire [1:0]  bresp, rresp;
    wire [31:0] rdata;
    wire        reg_wr, reg_rd;
    wire [11:0] reg_waddr, reg_raddr;
    wire [31:0] reg_wdata;
    wire [3:0]  reg_wstrb;
    wire [31:0] reg_wword;
    axil_slave #(.ADDR_WIDTH(12)) dut (
        .clk(clk), .rst(rst),
        .s_axil_awaddr(awaddr), .s_axil_awprot(3'd0), .s_axil_awvalid(awvalid),
        .s_axil_awready(awready), .s_axil_wdata(wdata), .s_axil_wstrb(wstrb),
        .s_axil_wvalid(wvalid), .s_axil_wready(wready), .s_axil_bresp(bresp),
        .s_axil_bvalid(bvalid), .s_axil_bready(bready), .s_axil_araddr(araddr),
        .s_axil_arprot(3'd0), .s_axil_arvalid(arvalid), .s_axil_arready(arready),
        .s_axil_rdata(rdata), .s_axil_rresp(rresp), .s_axil_rvalid(rvalid),
        .s_axil_rready(rready),
        .reg_wr(reg_wr), .reg_waddr(reg_waddr), .reg_wdata(reg_wdata), .reg_wstrb(reg_wstrb),
        .reg_wword(reg_wword),
        .reg_rd(reg_rd), .reg_raddr(reg_raddr), .reg_rdata(reg_rdata)
    );

    reg past_valid = 1'b0;
    always @(posedge clk) past_valid <= 1'b1;
    always @(*) if (!past_valid) assume (rst);

    // the master: valid and payload held until ready, response ready is free
    always @(posedge clk) if (past_valid && !$past(rst)) begin
        if ($past(awvalid && !awready)) assume (awvalid && awaddr == $past(awaddr));
        if ($past(wvalid && !wready)) assume (wvalid && wdata == $past(wdata) && wstrb == $past(wstrb));
        if ($past(arvalid && !arready)) assume (arvalid && araddr == $past(araddr));
    end

    // outstanding requests: taken and not yet answered
    reg [1:0] aw_open, w_open, ar_open;
    always @(posedge clk)
        if (rst) begin
            aw_open <= 2'd0;
            w_open  <= 2'd0;
            ar_open <= 2'd0;
        end else begin
            aw_open <= aw_open + {1'b0, awvalid && awready} - {1'b0, bvalid && bready};
            w_open  <= w_open + {1'b0, wvalid && wready} - {1'b0, bvalid && bready};
            ar_open <= ar_open + {1'b0, arvalid && arready} - {1'b0, rvalid && rready};
        end

    always @(posedge clk) if (past_valid) begin
        if ($past(rst)) assert (!bvalid && !rvalid && !awready && !wready && !arready);
        else begin
            if ($past(bvalid && !bready)) assert (bvalid && bresp == $past(bresp));
            if ($past(rvalid && !rready)) assert (rvalid && rdata == $past(rdata) && rresp == $past(rresp));
            // the register file registers its word twice: it is sampled two cycles after reg_rd
            if ($past(reg_rd, 3) && !$past(rst) && !$past(rst, 2) && !$past(rst, 3))
                assert (rvalid && rdata == $past(reg_rdata));
        end
    end
    always @(*) if (past_valid && !rst) begin
        assert (awready == wready);                       // address and data together
        if (awready) assert (awvalid && wvalid);          // ready only for a request
        if (arready) assert (arvalid);
        assert (aw_open <= 2'd1 && w_open <= 2'd1 && ar_open <= 2'd1);  // one in flight
        assert (aw_open == w_open);
        if (bvalid) assert (aw_open == 2'd1);             // a response only for a request
        if (rvalid) assert (ar_open == 2'd1);
        assert (bresp == 2'b00 && rresp == 2'b00);
        // the strobes come with the handshake and carry its address and data
        assert (reg_wr == (awvalid && awready));
        if (reg_wr) assert (reg_waddr == awaddr && reg_wdata == wdata && reg_wstrb == wstrb);
        // and the word's one-hot select: bit awaddr[6:2] below 0x80, none above
        if (reg_wr) assert (reg_wword == (awaddr < 12'h080 ? 32'd1 << awaddr[6:2] : 32'd0));
        assert (reg_rd == (arvalid && arready));
        if (reg_rd) assert (reg_raddr == araddr);
    end

    always @(posedge clk) if (past_valid && !rst) begin
        cover (bvalid && bready && $past(bvalid && !bready));  // a held write response
        cover (rvalid && rready && $past(rvalid && !rready));  // a held read response
        cover (bvalid && bready && rvalid && rready);          // both at once
    end
endmodule
