`resetall
`timescale 1ns / 1ps
`default_nettype none

// pipe_delay: a clock-enabled shift register that carries side information (pixel
// position tags, valid flags, record payloads) alongside a datapath of fixed latency, so
// every stage of the Harris pipeline stays aligned with the slot it belongs to.
module pipe_delay #(
    parameter integer WIDTH = 8,  // bits carried; >= 1
    parameter integer DEPTH = 1   // latency in enabled cycles; >= 1
) (
    input  wire             clk,
    input  wire             rst,   // synchronous, clears every stage to zero
    input  wire             ce,    // advance one slot
    input  wire [WIDTH-1:0] din,
    output wire [WIDTH-1:0] dout
);
    initial begin
        if (WIDTH < 1 || DEPTH < 1) begin
            $error("pipe_delay: WIDTH and DEPTH must be >= 1 (instance %m)");
            $finish;
        end
    end

    reg [WIDTH-1:0] sr [0:DEPTH-1];
    integer i;
    always @(posedge clk) begin
        if (rst) begin
            for (i = 0; i < DEPTH; i = i + 1) sr[i] <= {WIDTH{1'b0}};
        end else if (ce) begin
            sr[0] <= din;
            for (i = 1; i < DEPTH; i = i + 1) sr[i] <= sr[i-1];
        end
    end
    assign dout = sr[DEPTH-1];
endmodule

`resetall
