`resetall
`timescale 1ns / 1ps
`default_nettype none

// pipe_delay: a clock-enabled shift register that carries side information (pixel
// position tags, valid flags, record payloads) alongside a datapath of fixed latency, so
// every stage of the Harris pipeline stays aligned with the slot it belongs to.
// Only the top RST_BITS bits (the control bits: live, fin, valid) are reset; the others
// are payload, left without reset so that the delay maps to SRL16E/SRLC32E.
module pipe_delay #(
    parameter integer WIDTH    = 8,     // bits carried; >= 1
    parameter integer DEPTH    = 1,     // latency in enabled cycles; >= 1
    parameter integer RST_BITS = WIDTH  // top bits cleared by rst; 0 ..= WIDTH
) (
    input  wire             clk,
    input  wire             rst,   // synchronous, clears the control bits of every stage
    input  wire             ce,    // advance one slot
    input  wire [WIDTH-1:0] din,
    output wire [WIDTH-1:0] dout
);
    initial begin
        if (WIDTH < 1 || DEPTH < 1 || RST_BITS < 0 || RST_BITS > WIDTH) begin
            $error("pipe_delay: need WIDTH, DEPTH >= 1 and 0 <= RST_BITS <= WIDTH (instance %m)");
            $finish;
        end
    end

    integer i;
    wire unused_rst = rst;  // with RST_BITS = 0 nothing is reset
    generate
        if (RST_BITS > 0) begin : g_ctrl
            reg [RST_BITS-1:0] c [0:DEPTH-1];
            always @(posedge clk) begin
                if (rst) begin
                    for (i = 0; i < DEPTH; i = i + 1) c[i] <= {RST_BITS{1'b0}};
                end else if (ce) begin
                    c[0] <= din[WIDTH-1 -: RST_BITS];
                    for (i = 1; i < DEPTH; i = i + 1) c[i] <= c[i-1];
                end
            end
            assign dout[WIDTH-1 -: RST_BITS] = c[DEPTH-1];
        end
        if (RST_BITS < WIDTH) begin : g_pay
            localparam integer PW = WIDTH - RST_BITS;
            reg [PW-1:0] p [0:DEPTH-1];
            always @(posedge clk) begin
                if (ce) begin
                    p[0] <= din[PW-1:0];
                    for (i = 1; i < DEPTH; i = i + 1) p[i] <= p[i-1];
                end
            end
            assign dout[PW-1:0] = p[DEPTH-1];
        end
    endgenerate
endmodule

`resetall
