`resetall
`timescale 1ns / 1ps
`default_nettype none

// pipe_shift: pipe_delay without a reset, for payload (positions, scores, record fields)
// whose slot is marked valid by control bits that travel in a pipe_delay beside it: with
// no reset and no initial value the stages map to shift-register LUTs (SRL16E/SRLC32E).
module pipe_shift #(
    parameter integer WIDTH = 8,  // bits carried; >= 1
    parameter integer DEPTH = 1   // latency in enabled cycles; >= 1
) (
    input  wire             clk,
    input  wire             ce,    // advance one slot
    input  wire [WIDTH-1:0] din,
    output wire [WIDTH-1:0] dout
);
    initial begin
        if (WIDTH < 1 || DEPTH < 1) begin
            $error("pipe_shift: WIDTH and DEPTH must be >= 1 (instance %m)");
            $finish;
        end
    end

    reg [WIDTH-1:0] sr [0:DEPTH-1];
    integer i;
    always @(posedge clk) begin
        if (ce) begin
            sr[0] <= din;
            for (i = 1; i < DEPTH; i = i + 1) sr[i] <= sr[i-1];
        end
    end
    assign dout = sr[DEPTH-1];
endmodule

`resetall
