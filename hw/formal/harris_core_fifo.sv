`default_nettype none
// harris_core: the record FIFO never overflows (no push into a full FIFO without a pop
// in the same cycle, whose read takes the old head first), for any input, any register
// writes (SOFT_RESET included), any TREADY and any corner pattern (the datapath's
// outputs are free, harris_core_live.sby). Proved by k-induction. The FIFO's count and
// strobes are internal: harris_core_live.sby drives the tap_* wires from the flattened
// core with `connect` (Yosys 0.71 resolves no hierarchical references).
module harris_core_fifo #(
    parameter integer MAX_WIDTH  = 16,
    parameter integer MAX_HEIGHT = 16,
    parameter integer FIFO_DEPTH = 4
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
    localparam integer FAW = $clog2(FIFO_DEPTH);
    wire        s_axis_tready, m_axis_tvalid, m_axis_tlast;
    wire [63:0] m_axis_tdata;
    wire [7:0]  m_axis_tkeep;
    wire        s_axil_awready, s_axil_wready, s_axil_bvalid, s_axil_arready, s_axil_rvalid;
    wire [1:0]  s_axil_bresp, s_axil_rresp;
    wire [31:0] s_axil_rdata;
    wire        irq;
    harris_core #(
        .MAX_WIDTH(MAX_WIDTH), .MAX_HEIGHT(MAX_HEIGHT), .FIFO_DEPTH(FIFO_DEPTH)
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

    reg past_valid = 1'b0;
    always @(posedge clk) past_valid <= 1'b1;
    always @(*) assume (rst == !past_valid);

    // driven by `connect` in harris_core_live.sby
    wire [FAW:0] tap_fifo_count;
    wire         tap_push, tap_pop;
    always @(*) if (!rst) begin
        no_overflow: assert (!(tap_push && !tap_pop && tap_fifo_count == FIFO_DEPTH));
        count_ok:    assert (tap_fifo_count <= FIFO_DEPTH);
    end
    always @(posedge clk) if (past_valid && !rst) begin
        cover (tap_fifo_count == FIFO_DEPTH);                 // it does fill
        cover (tap_fifo_count == FIFO_DEPTH && tap_pop);    // and drains from full
    end
endmodule
