`resetall
`timescale 1ns / 1ps
`default_nettype none

// axil_slave: the AXI4-Lite protocol, kept apart from the register file (STYLE.md). It
// turns bus transactions into a strobe interface: reg_wr (one cycle, address, its word
// one-hot, data, byte strobes) and reg_rd (one cycle, address); reg_rdata, registered
// twice by the register file, is sampled two cycles after reg_rd.
// One transaction of each kind in flight; every response is OKAY (SPEC.md §8: unmapped
// offsets read 0 and ignore writes).
module axil_slave #(
    parameter integer ADDR_WIDTH = 12, // byte address bits of the window (4 KiB)
    parameter integer LOW_WIDTH  = 7   // reg_raddr_low, reg_wword: the words below 2^LOW_WIDTH
) (
    input  wire                  clk,
    input  wire                  rst,
    input  wire [ADDR_WIDTH-1:0] s_axil_awaddr,
    input  wire [2:0]            s_axil_awprot,
    input  wire                  s_axil_awvalid,
    output reg                   s_axil_awready,
    input  wire [31:0]           s_axil_wdata,
    input  wire [3:0]            s_axil_wstrb,
    input  wire                  s_axil_wvalid,
    output reg                   s_axil_wready,
    output wire [1:0]            s_axil_bresp,
    output reg                   s_axil_bvalid,
    input  wire                  s_axil_bready,
    input  wire [ADDR_WIDTH-1:0] s_axil_araddr,
    input  wire [2:0]            s_axil_arprot,
    input  wire                  s_axil_arvalid,
    output reg                   s_axil_arready,
    output reg  [31:0]           s_axil_rdata,
    output wire [1:0]            s_axil_rresp,
    output reg                   s_axil_rvalid,
    input  wire                  s_axil_rready,
    // strobe interface to the register file
    output reg                   reg_wr,
    (* max_fanout = 16 *) output reg [ADDR_WIDTH-1:0] reg_waddr,
    // the word written, one-hot, when reg_waddr < 2^LOW_WIDTH (all zero above): decoded
    // here from the bus, so that each of the register file's write enables is one LUT
    output reg  [(1 << (LOW_WIDTH - 2)) - 1:0] reg_wword,
    output reg  [31:0]           reg_wdata,
    output reg  [3:0]            reg_wstrb,
    output reg                   reg_rd,
    // (replicated by Vivado: the register file's read select fans out to every bit)
    (* max_fanout = 16 *) output reg [ADDR_WIDTH-1:0] reg_raddr,
    output reg                   reg_raddr_low,  // reg_raddr < 2^LOW_WIDTH
    input  wire [31:0]           reg_rdata
);
    localparam integer WORDS = 1 << (LOW_WIDTH - 2);
    function [WORDS-1:0] word_hot(input [ADDR_WIDTH-3:0] w);   // the address's word
        integer i;
        for (i = 0; i < WORDS; i = i + 1)
            word_hot[i] = w[ADDR_WIDTH-3:LOW_WIDTH-2] == 0 && w[LOW_WIDTH-3:0] == i[LOW_WIDTH-3:0];
    endfunction
    assign s_axil_bresp = 2'b00;
    assign s_axil_rresp = 2'b00;
    wire unused_prot = &{1'b0, s_axil_awprot, s_axil_arprot};

    reg rd_pending;
    reg rd_wait, rd_take;   // reg_rd one and two cycles on: the register file's word is
                            // registered twice (its select, then the word)
    always @(posedge clk) begin
        rd_wait <= !rst && reg_rd;
        rd_take <= !rst && rd_wait;
    end

    always @(posedge clk) begin
        if (rst) begin
            s_axil_awready <= 1'b0;
            s_axil_wready  <= 1'b0;
            s_axil_bvalid  <= 1'b0;
            s_axil_arready <= 1'b0;
            s_axil_rvalid  <= 1'b0;
            reg_wr         <= 1'b0;
            reg_rd         <= 1'b0;
            rd_pending     <= 1'b0;
        end else begin
            // write: take address and data together, answer once
            reg_wr         <= 1'b0;
            s_axil_awready <= 1'b0;
            s_axil_wready  <= 1'b0;
            if (s_axil_bvalid && s_axil_bready) s_axil_bvalid <= 1'b0;
            if (s_axil_awready) s_axil_bvalid <= 1'b1;  // after both handshakes
            if (s_axil_awvalid && s_axil_wvalid && !s_axil_awready && !s_axil_bvalid) begin
                s_axil_awready <= 1'b1;
                s_axil_wready  <= 1'b1;
                reg_wr         <= 1'b1;
                reg_waddr      <= s_axil_awaddr;
                reg_wword      <= word_hot(s_axil_awaddr[ADDR_WIDTH-1:2]);
                reg_wdata      <= s_axil_wdata;
                reg_wstrb      <= s_axil_wstrb;
            end
            // read: strobe, sample one cycle later, answer
            reg_rd         <= 1'b0;
            s_axil_arready <= 1'b0;
            if (s_axil_rvalid && s_axil_rready) s_axil_rvalid <= 1'b0;
            if (s_axil_arvalid && !s_axil_arready && !s_axil_rvalid && !rd_pending) begin
                s_axil_arready <= 1'b1;
                reg_rd         <= 1'b1;
                reg_raddr      <= s_axil_araddr;
                reg_raddr_low  <= s_axil_araddr[ADDR_WIDTH-1:LOW_WIDTH] == 0;
                rd_pending     <= 1'b1;
            end
            // the register file's word is registered there: it is sampled two cycles on
            if (rd_take) begin
                s_axil_rvalid <= 1'b1;
                rd_pending    <= 1'b0;
            end
        end
    end
    // the read data, not reset (rvalid is): its enable is rd_take alone
    always @(posedge clk) begin
        if (rd_take) s_axil_rdata <= reg_rdata;
    end
endmodule

`resetall
