`resetall
`timescale 1ns / 1ps
`default_nettype none

// conv_naive: the O(N^2) reference for conv_factored (same ports, same result, same line
// buffers): an N x N register window and one multiply-add per kernel tap,
// K[j][k] = sum_r U_r[j] * V_r[k]. It exists only to be synthesised beside
// conv_factored (hw/README.md, area table).
module conv_naive #(
    parameter integer N         = 5,     // kernel side, odd, 3 ..= 15
    parameter integer RANK      = 1,     // separable terms of K, 1 ..= 4
    parameter integer TW        = 16,    // tap bits (signed)
    parameter [RANK*N*TW-1:0] U = 0,     // as conv_factored; 0: binomial
    parameter [RANK*N*TW-1:0] V = 0,
    parameter integer MAX_WIDTH = 2048,
    parameter integer AW        = 11,
    parameter integer OW        = 48
) (
    input  wire                 clk,
    input  wire                 ce,
    input  wire [7:0]           pix,
    input  wire [AW-1:0]        col,
    output reg  signed [OW-1:0] out
);
    initial begin
        if (N < 3 || N > 15 || N % 2 != 1 || RANK < 1 || RANK > 4) begin
            $error("conv_naive: N must be odd in 3..15, RANK in 1..4 (instance %m)");
            $finish;
        end
    end

    function [RANK*N*TW-1:0] binomial(input integer n);
        integer r, j, c;
        begin
            binomial = {RANK*N*TW{1'b0}};
            for (r = 0; r < RANK; r = r + 1) begin
                c = 1;
                for (j = 0; j < n; j = j + 1) begin
                    binomial[(r*n + j)*TW +: TW] = c[TW-1:0];
                    c = c * (n - 1 - j) / (j + 1);
                end
            end
        end
    endfunction
    localparam [RANK*N*TW-1:0] UT = (U == 0) ? binomial(N) : U;
    localparam [RANK*N*TW-1:0] VT = (V == 0) ? binomial(N) : V;

    function signed [2*TW+1:0] tap2(input integer j, input integer k);
        integer r;
        reg signed [TW-1:0] a, b;
        begin
            tap2 = 0;
            for (r = 0; r < RANK; r = r + 1) begin
                a = UT[(r*N + j)*TW +: TW];
                b = VT[(r*N + k)*TW +: TW];
                tap2 = tap2 + a * b;
            end
        end
    endfunction

    wire [(N-1)*8-1:0] colw;
    reg  [7:0]         p1;
    reg  [AW-1:0]      a1;
    wire [(N-1)*8-1:0] wword = {colw[(N-2)*8-1:0], p1};
    line_buffer #(.DEPTH(MAX_WIDTH), .WIDTH((N-1)*8), .AW(AW)) lb (
        .clk(clk), .ce(ce), .raddr(col), .rdata(colw), .waddr(a1), .wdata(wword)
    );
    always @(posedge clk) begin
        if (ce) begin
            p1 <= pix;
            a1 <= col;
        end
    end
    wire unused_top = &{1'b0, colw[(N-1)*8-1:(N-2)*8]};

    // the N x N window: win[j][k], row j (0 oldest), column k (N-1 newest)
    wire [7:0] cur [0:N-1];
    genvar j, k;
    generate
        for (j = 0; j < N - 1; j = j + 1) begin : g_cur
            assign cur[j] = colw[(N-2-j)*8 +: 8];
        end
    endgenerate
    assign cur[N-1] = p1;

    wire [N*N*8-1:0] winf;  // pixel (j, k) at (j*N + k)*8
    generate
        for (j = 0; j < N; j = j + 1) begin : g_wr
            reg [7:0] sr [0:N-2];  // sr[0] one slot back
            integer q;
            always @(posedge clk) begin
                if (ce) begin
                    sr[0] <= cur[j];
                    for (q = 1; q < N - 1; q = q + 1) sr[q] <= sr[q-1];
                end
            end
            for (k = 0; k < N; k = k + 1) begin : g_wc
                assign winf[(j*N + k)*8 +: 8] = (k == N - 1) ? cur[j] : sr[N-2-k];
            end
        end
    endgenerate

    // one multiply-add per tap
    reg signed [OW-1:0] acc;
    integer a, b;
    always @(*) begin
        acc = {OW{1'b0}};
        for (a = 0; a < N; a = a + 1)
            for (b = 0; b < N; b = b + 1)
                acc = acc + $signed({{(OW-8){1'b0}}, winf[(a*N + b)*8 +: 8]}) * tap2(a, b);
    end

    always @(posedge clk) begin
        if (ce) out <= acc;
    end
endmodule

`resetall
