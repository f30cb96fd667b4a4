`resetall
`timescale 1ns / 1ps
`default_nettype none

// conv_factored: an N x N convolution of 8-bit pixels in the paper's factored form, for
// the area comparison with conv_naive (hw/AREA.md). A separable kernel K = u (x) v is a
// window accumulator (N-1 line buffers of pixels) feeding a vertical 1-D pass (N taps)
// and a horizontal 1-D pass (N taps over a shift register): O(N) multipliers instead of
// O(N^2). A kernel that is not separable is taken in its low-rank form
// K = sum_r u_r (x) v_r (an SVD truncated to RANK terms, `harrier kernel`): RANK pairs of
// passes over the one shared set of line buffers, summed by an adder tree.
//
// Pipelined as the core is: line-buffer read plus an output register, every multiply
// between registers (DSP48 A/B and M registers), every adder tree registered per level.
// The output is exact: out = sum_{j,k} K[j][k] * pix(row j, column k) with integer taps
// K[j][k] = sum_r U_r[j] * V_r[k], row 0 and column 0 the oldest of the window whose
// newest pixel was presented LAT = 5 + 2*clog2(N) + clog2(RANK) enabled cycles earlier.
//
// Coefficient format: signed TW-bit integers (the kernel's scale is one power of two,
// chosen by `harrier kernel`). PROG = 0: constant taps U, V (parameters). PROG = 1:
// coefficient registers loaded through the coef port, one tap a cycle (independent of
// ce): address a < RANK*N is U tap a (term a / N, tap a % N), RANK*N <= a < 2*RANK*N is
// V tap a - RANK*N.
module conv_factored #(
    parameter integer N         = 5,     // kernel side, odd, 3 ..= 31
    parameter integer RANK      = 1,     // separable terms, 1 ..= 4
    parameter integer TW        = 12,    // tap bits (signed), 2 ..= 18
    parameter integer PROG      = 0,     // 0: constant taps U, V; 1: coefficient registers
    // taps, term r tap j at [(r*N + j)*TW +: TW]; 0 selects a tent (1, 2, .., R+1, .., 1)
    parameter [RANK*N*TW-1:0] U = 0,     // vertical taps (row j of the window)
    parameter [RANK*N*TW-1:0] V = 0,     // horizontal taps (column k)
    parameter integer MAX_WIDTH = 2048,  // line-buffer depth, pixels
    parameter integer AW        = 11,    // $clog2(MAX_WIDTH)
    parameter integer OW        = 48     // output bits (signed)
) (
    input  wire                 clk,
    input  wire                 ce,
    input  wire [7:0]           pix,
    input  wire [AW-1:0]        col,     // column of the slot, 0 ..= WIDTH-1 (WIDTH >= 3)
    input  wire                 coef_we,   // PROG = 1: write coef_data to tap coef_addr
    input  wire [9:0]           coef_addr,
    input  wire [TW-1:0]        coef_data,
    output reg  signed [OW-1:0] out
);
    function integer clog2(input integer v);
        integer t;
        begin
            clog2 = 0;
            for (t = v - 1; t > 0; t = t / 2) clog2 = clog2 + 1;
        end
    endfunction
    localparam integer PW  = TW + 8;               // pixel x tap, exact
    localparam integer VW  = PW + clog2(N);        // vertical sum (<= 25 bits: one DSP48)
    localparam integer HPW = VW + TW;              // vertical sum x tap
    localparam integer HW  = HPW + clog2(N);       // horizontal sum
    localparam integer TOW = HW + clog2(RANK);     // sum of the terms

    initial begin
        if (N < 3 || N > 31 || N % 2 != 1 || RANK < 1 || RANK > 4 || TW < 2 || TW > 18
            || (PROG != 0 && PROG != 1) || OW < TOW) begin
            $error("conv_factored: N odd in 3..31, RANK 1..4, TW 2..18, PROG 0/1, OW >= %0d (instance %m)", TOW);
            $finish;
        end
    end

    /* verilator lint_off UNUSEDSIGNAL */  // t's high bits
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
    /* verilator lint_on UNUSEDSIGNAL */
    localparam [RANK*N*TW-1:0] UT = (U == 0) ? tent(N) : U;
    localparam [RANK*N*TW-1:0] VT = (V == 0) ? tent(N) : V;

    // ------------------------------------------------ taps
    wire [RANK*N*TW-1:0] uc, vc;
    genvar a, j, r;
    generate
        if (PROG != 0) begin : g_prog
            reg [RANK*N*TW-1:0] ur, vr;
            for (a = 0; a < RANK * N; a = a + 1) begin : g_tap
                localparam integer AI = RANK * N + a;
                localparam [9:0] AU = a, AV = AI[9:0];
                always @(posedge clk) begin
                    if (coef_we && coef_addr == AU) ur[a*TW +: TW] <= coef_data;
                    if (coef_we && coef_addr == AV) vr[a*TW +: TW] <= coef_data;
                end
            end
            assign uc = ur;
            assign vc = vr;
        end else begin : g_const
            assign uc = UT;
            assign vc = VT;
            wire unused_coef = &{1'b0, coef_we, coef_addr, coef_data};
        end
    endgenerate

    // ------------------------------------------------ window accumulator
    // the column of N pixels for every slot: line buffer (registered read) + output
    // register; the word is written back, with the new pixel appended, two slots later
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

    // row j of the column, j = 0 oldest .. N-1 newest
    wire [7:0] row [0:N-1];
    generate
        for (j = 0; j < N - 1; j = j + 1) begin : g_row
            assign row[j] = colr[(N-2-j)*8 +: 8];
        end
    endgenerate
    assign row[N-1] = p2;

    // ------------------------------------------------ the terms
    wire [RANK*HW-1:0] terms;
    generate
        for (r = 0; r < RANK; r = r + 1) begin : g_rank
            // vertical 1-D pass: registered products, registered tree
            reg  [N*PW-1:0] mv;
            integer q;
            always @(posedge clk) begin
                if (ce) begin
                    for (q = 0; q < N; q = q + 1)
                        mv[q*PW +: PW] <= $signed({1'b0, row[q]}) * $signed(uc[(r*N + q)*TW +: TW]);
                end
            end
            wire signed [VW-1:0] vs;
            add_tree #(.COUNT(N), .IW(PW), .OW(VW)) vt (.clk(clk), .ce(ce), .in(mv), .out(vs));

            // horizontal 1-D pass over the last N vertical sums: x[k], k = N-1 newest
            reg  signed [VW-1:0] hs [0:N-2];  // hs[0] one slot back
            wire [N*VW-1:0] x;
            always @(posedge clk) begin
                if (ce) begin
                    hs[0] <= vs;
                    for (q = 1; q < N - 1; q = q + 1) hs[q] <= hs[q-1];
                end
            end
            for (j = 0; j < N - 1; j = j + 1) begin : g_x
                assign x[j*VW +: VW] = hs[N-2-j];
            end
            assign x[(N-1)*VW +: VW] = vs;
            reg  [N*HPW-1:0] mh;
            always @(posedge clk) begin
                if (ce) begin
                    for (q = 0; q < N; q = q + 1)
                        mh[q*HPW +: HPW] <= $signed(x[q*VW +: VW]) * $signed(vc[(r*N + q)*TW +: TW]);
                end
            end
            wire signed [HW-1:0] hsum;
            add_tree #(.COUNT(N), .IW(HPW), .OW(HW)) ht (.clk(clk), .ce(ce), .in(mh), .out(hsum));
            assign terms[r*HW +: HW] = hsum;
        end
    endgenerate

    wire signed [TOW-1:0] total;
    add_tree #(.COUNT(RANK), .IW(HW), .OW(TOW)) rt (.clk(clk), .ce(ce), .in(terms), .out(total));
    always @(posedge clk) begin
        if (ce) out <= {{(OW-TOW+1){total[TOW-1]}}, total[TOW-2:0]};
    end
endmodule

`resetall
