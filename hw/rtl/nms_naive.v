`resetall
`timescale 1ns / 1ps
`default_nettype none

// nms_naive: the O(N^2) reference for nms_factored: an N x N register window of scores
// and N^2 - 1 comparisons with the centre, with the spec's raster tie rule (strictly
// greater than the neighbours before it in raster order, at least as great as those
// after it). It exists to be synthesised beside nms_factored (hw/README.md, area table)
// and as the oracle of its test bench. Latency 2: is_max belongs to the window whose
// newest slot was presented two enabled cycles earlier.
module nms_naive #(
    parameter integer N         = 5,     // window side, odd, 3 ..= 31
    parameter integer SW        = 32,    // score bits (signed)
    parameter integer MAX_WIDTH = 2048,  // line-buffer depth
    parameter integer AW        = 11     // $clog2(MAX_WIDTH)
) (
    input  wire                 clk,
    input  wire                 ce,
    input  wire signed [SW-1:0] score,
    input  wire [AW-1:0]        col,
    output reg                  is_max
);
    localparam integer R = (N - 1) / 2;
    initial begin
        if (N < 3 || N > 31 || N % 2 != 1) begin
            $error("nms_naive: N must be odd in 3..31 (instance %m)");
            $finish;
        end
    end

    wire [(N-1)*SW-1:0] colw;
    reg  [SW-1:0]       s1;
    reg  [AW-1:0]       a1;
    line_buffer #(.DEPTH(MAX_WIDTH), .WIDTH((N-1)*SW), .AW(AW)) lb (
        .clk(clk), .ce(ce), .raddr(col), .rdata(colw), .waddr(a1),
        .wdata({colw[(N-2)*SW-1:0], s1})
    );
    always @(posedge clk) begin
        if (ce) begin
            s1 <= score;
            a1 <= col;
        end
    end
    wire unused_top = &{1'b0, colw[(N-1)*SW-1:(N-2)*SW]};

    // window (j, k): row j (0 oldest), column k (N-1 newest), at (j*N + k)*SW
    wire [N*N*SW-1:0] winf;
    genvar j, k;
    generate
        for (j = 0; j < N; j = j + 1) begin : g_row
            wire [SW-1:0] cur = (j == N - 1) ? s1 : colw[(N-2-j)*SW +: SW];
            reg  [SW-1:0] sr [0:N-2];
            integer q;
            always @(posedge clk) begin
                if (ce) begin
                    sr[0] <= cur;
                    for (q = 1; q < N - 1; q = q + 1) sr[q] <= sr[q-1];
                end
            end
            for (k = 0; k < N; k = k + 1) begin : g_col
                assign winf[(j*N + k)*SW +: SW] = (k == N - 1) ? cur : sr[N-2-k];
            end
        end
    endgenerate

    wire signed [SW-1:0] c = winf[(R*N + R)*SW +: SW];
    reg win;
    integer a, b;
    always @(*) begin
        win = 1'b1;
        for (a = 0; a < N; a = a + 1)
            for (b = 0; b < N; b = b + 1)
                if (a < R || (a == R && b < R)) begin
                    if (!($signed(winf[(a*N + b)*SW +: SW]) < c)) win = 1'b0;
                end else if (a > R || b > R) begin
                    if (!($signed(winf[(a*N + b)*SW +: SW]) <= c)) win = 1'b0;
                end
    end
    always @(posedge clk) begin
        if (ce) is_max <= win;
    end
endmodule

`resetall
