`resetall
`timescale 1ns / 1ps
`default_nettype none

// line_buffer: the rows of a sliding window, one word per column, in inferred block RAM
// (simple dual port, registered read). A window stage reads the column of the incoming
// slot, appends the new value and writes the word back one slot later, so a 2-D window
// over N rows costs one memory of N-1 rows and no per-row shifting logic.
module line_buffer #(
    parameter integer DEPTH = 2048,  // columns (MAX_WIDTH); >= 16
    parameter integer WIDTH = 8,     // bits per column word (rows x value bits); >= 1
    parameter integer AW    = 11     // address bits, $clog2(DEPTH)
) (
    input  wire             clk,
    input  wire             ce,      // read and write happen only on enabled cycles
    input  wire [AW-1:0]    raddr,
    output reg  [WIDTH-1:0] rdata,   // mem[raddr] one enabled cycle later; held while !ce
    input  wire [AW-1:0]    waddr,
    input  wire [WIDTH-1:0] wdata
);
    initial begin
        if (DEPTH < 16 || WIDTH < 1 || (1 << AW) < DEPTH) begin
            $error("line_buffer: need DEPTH >= 16, WIDTH >= 1, 2**AW >= DEPTH (instance %m)");
            $finish;
        end
    end

    (* ram_style = "block" *)
    reg [WIDTH-1:0] mem [0:DEPTH-1];

    always @(posedge clk) begin
        if (ce) rdata <= mem[raddr];
    end
    always @(posedge clk) begin
        if (ce) mem[waddr] <= wdata;
    end
endmodule

`resetall
