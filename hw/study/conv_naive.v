`resetall
`timescale 1ns / 1ps
`default_nettype none

// conv_naive: the O(N^2) reference for conv_factored, built to the same standard (same
// ports, same exact result, same line buffers with an output register): an N x N register
// window, one registered multiply per kernel tap (DSP48 A/B and M registers) and a
// registered adder tree over the N^2 products. It exists to be synthesised beside
// conv_factored (hw/AREA.md) and as its reference in hw/study/tb/conv.
//
// out = sum_{j,k} K[j][k] * pix(row j, column k), row 0 and column 0 the oldest, of the
// window whose newest pixel was presented LAT = 4 + clog2(N*N) enabled cycles earlier.
// PROG = 0: K[j][k] = sum_r U_r[j] * V_r[k] from the parameters (conv_factored's
// format). PROG = 1: N^2 coefficient registers of KW bits, tap K[j][k] at coef address
// j*N + k, loaded through the coef port one tap a cycle (independent of ce).
module conv_naive #(
    parameter integer N         = 5,       // kernel side, odd, 3 ..= 31
    parameter integer RANK      = 1,       // separable terms of K (PROG = 0), 1 ..= 4
    parameter integer TW        = 12,      // bits of the U, V taps (signed)
    parameter integer KW        = 2 * TW,  // bits of a kernel tap K[j][k] (signed), <= 32
    parameter integer PROG      = 0,       // 0: constant taps from U, V; 1: registers
    parameter [RANK*N*TW-1:0] U = 0,       // as conv_factored; 0: a tent
    parameter [RANK*N*TW-1:0] V = 0,
    parameter integer MAX_WIDTH = 2048,
    parameter integer AW        = 11,
    parameter integer OW        = 48
) (
    input  wire                 clk,
    input  wire                 ce,
    input  wire [7:0]           pix,
    input  wire [AW-1:0]        col,
    input  wire                 coef_we,
    input  wire [9:0]           coef_addr,
    input  wire [KW-1:0]        coef_data,
    output reg  signed [OW-1:0] out
);
    function integer clog2(input integer v);
        integer t;
        begin
            clog2 = 0;
            for (t = v - 1; t > 0; t = t / 2) clog2 = clog2 + 1;
        end
    endfunction
    localparam integer PW  = KW + 8;             // pixel x tap, exact
    localparam integer TOW = PW + clog2(N * N);  // the sum

    initial begin
        if (N < 3 || N > 31 || N % 2 != 1 || RANK < 1 || RANK > 4 || TW < 2 || TW > 18
            || KW < 2 || KW > 32 || (PROG != 0 && PROG != 1) || OW < TOW) begin
            $error("conv_naive: N odd in 3..31, RANK 1..4, TW 2..18, KW 2..32, PROG 0/1, OW >= %0d (instance %m)", TOW);
            $finish;
        end
    end

    /* verilator lint_off UNUSEDSIGNAL */  // the high bits of the integer temporaries
    function [RANK*N*TW-1:0] tent(input integer n);
        integer r, j, t;
        begin
            tent = {RANK*N*TW{1'b0}};
            for (r = 0; r < RANK; r = r + 1)
                for (j = 0; j < n; j = j + 1) begin
                    t = ((j < n / 2) ? j + 1 : n - j) * (((1 << (TW - 1)) - 1) / (n / 2 + 1));
                    tent[(r*n + j)*TW +: TW] = t[TW-1:0];
                end
        end
    endfunction
    localparam [RANK*N*TW-1:0] UT = (U == 0) ? tent(N) : U;
    localparam [RANK*N*TW-1:0] VT = (V == 0) ? tent(N) : V;

    // K[j][k] = sum_r U_r[j] * V_r[k] (exact while it fits KW bits)
    function [N*N*KW-1:0] kernel(input integer n);
        integer r, j, k, s;
        reg signed [TW-1:0] a, b;
        begin
            kernel = 0;
            for (j = 0; j < n; j = j + 1)
                for (k = 0; k < n; k = k + 1) begin
                    s = 0;
                    for (r = 0; r < RANK; r = r + 1) begin
                        a = UT[(r*n + j)*TW +: TW];
                        b = VT[(r*n + k)*TW +: TW];
                        s = s + a * b;
                    end
                    kernel[(j*n + k)*KW +: KW] = s[KW-1:0];
                end
        end
    endfunction
    /* verilator lint_on UNUSEDSIGNAL */

    // ------------------------------------------------ taps
    wire [N*N*KW-1:0] kc;
    genvar a, j, k;
    generate
        if (PROG != 0) begin : g_prog
            reg [N*N*KW-1:0] kr;
            for (a = 0; a < N * N; a = a + 1) begin : g_tap
                localparam [9:0] AK = a;
                always @(posedge clk) begin
                    if (coef_we && coef_addr == AK) kr[a*KW +: KW] <= coef_data;
                end
            end
            assign kc = kr;
        end else begin : g_const
            assign kc = kernel(N);
            wire unused_coef = &{1'b0, coef_we, coef_addr, coef_data};
        end
    endgenerate

    // ------------------------------------------------ window
    wire [(N-1)*8-1:0] colw;
    reg  [(N-1)*8-1:0] colr;
    reg  [7:0]         p1, p2;
    reg  [AW-1:0]      a1, a2;
    line_buffer #(.DEPTH(MAX_WIDTH), .WIDTH((N-1)*8), .AW(AW)) lb (
        .clk(clk), .ce(ce), .raddr(col), .rdata(colw), .waddr(a2),
        .wdata({colr[(N-2)*8-1:0], p2})
    );
    always @(posedge clk) begin
        if (ce) begin
            p1   <= pix;
            a1   <= col;
            p2   <= p1;
            a2   <= a1;
            colr <= colw;
        end
    end
    wire unused_top = &{1'b0, colr[(N-1)*8-1:(N-2)*8]};

    // the N x N window: pixel (j, k) at (j*N + k)*8, row j (0 oldest), column k (N-1 newest)
    wire [N*N*8-1:0] win;
    generate
        for (j = 0; j < N; j = j + 1) begin : g_wr
            wire [7:0] cur;
            if (j == N - 1) begin : g_new
                assign cur = p2;
            end else begin : g_old
                assign cur = colr[(N-2-j)*8 +: 8];
            end
            reg [7:0] sr [0:N-2];  // sr[0] one slot back
            integer q;
            always @(posedge clk) begin
                if (ce) begin
                    sr[0] <= cur;
                    for (q = 1; q < N - 1; q = q + 1) sr[q] <= sr[q-1];
                end
            end
            for (k = 0; k < N - 1; k = k + 1) begin : g_wc
                assign win[(j*N + k)*8 +: 8] = sr[N-2-k];
            end
            assign win[(j*N + N - 1)*8 +: 8] = cur;
        end
    endgenerate

    // ------------------------------------------------ N^2 registered products, one tree
    reg [N*N*PW-1:0] m;
    integer t;
    always @(posedge clk) begin
        if (ce) begin
            for (t = 0; t < N * N; t = t + 1)
                m[t*PW +: PW] <= $signed({1'b0, win[t*8 +: 8]}) * $signed(kc[t*KW +: KW]);
        end
    end
    wire signed [TOW-1:0] total;
    add_tree #(.COUNT(N * N), .IW(PW), .OW(TOW)) tree (.clk(clk), .ce(ce), .in(m), .out(total));
    always @(posedge clk) begin
        if (ce) out <= {{(OW-TOW+1){total[TOW-1]}}, total[TOW-2:0]};
    end
endmodule

`resetall
