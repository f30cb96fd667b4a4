`resetall
`timescale 1ns / 1ps
`default_nettype none

// line_buffer: the rows of a sliding window, one word per column, in inferred block RAM
// (simple dual port). A window stage reads the column of the incoming slot, appends the
// new value and writes the word back READ_LATENCY slots later, so a 2-D window over N
// rows costs one memory of N-1 rows and no per-row shifting logic. READ_LATENCY = 2 adds
// the output register (the RAMB's DO_REG slot) after the memory's read register, so the
// BRAM's slow clock-to-out never meets logic in the same cycle.
// No reset: the contents of a row not yet written are masked by the window stages.
module line_buffer #(
    parameter integer DEPTH        = 2048,  // columns (MAX_WIDTH); >= 16
    parameter integer WIDTH        = 8,     // bits per column word (rows x value bits); >= 1
    parameter integer AW           = 11,    // address bits, $clog2(DEPTH)
    parameter integer READ_LATENCY = 1      // enabled cycles from raddr to rdata: 1 or 2
) (
    input  wire             clk,
    input  wire             ce,      // read and write happen only on enabled cycles
    input  wire [AW-1:0]    raddr,
    output wire [WIDTH-1:0] rdata,   // mem[raddr] READ_LATENCY enabled cycles later
    input  wire [AW-1:0]    waddr,
    input  wire [WIDTH-1:0] wdata
);
    initial begin
        if (DEPTH < 16 || WIDTH < 1 || (1 << AW) < DEPTH
            || (READ_LATENCY != 1 && READ_LATENCY != 2)) begin
            $error("line_buffer: need DEPTH >= 16, WIDTH >= 1, 2**AW >= DEPTH, READ_LATENCY 1 or 2 (instance %m)");
            $finish;
        end
    end

    (* ram_style = "block" *)
    reg [WIDTH-1:0] mem [0:DEPTH-1];
    reg [WIDTH-1:0] rd1;

    always @(posedge clk) begin
        if (ce) rd1 <= mem[raddr];
    end
    always @(posedge clk) begin
        if (ce) mem[waddr] <= wdata;
    end
    generate
        if (READ_LATENCY == 2) begin : g_doreg
            reg [WIDTH-1:0] rd2;
            always @(posedge clk) begin
                if (ce) rd2 <= rd1;
            end
            assign rdata = rd2;
        end else begin : g_direct
            assign rdata = rd1;
        end
    endgenerate
endmodule

`resetall
