`resetall
`timescale 1ns / 1ps
`default_nettype none

// conv_naive: the O(N^2) reference for conv_factored, built to the same standard (same
// ports, same exact result, same line buffers with an output register): an N x N register
// window, one registered multiply per kernel tap (DSP48 A/B and M registers) and a
// registered adder tree over the products. It exists to be synthesised beside
// conv_factored (hw/AREA.md) and as its reference in hw/study/tb/conv.
//
// out = sum_{j,k} K[j][k] * pix(row j, column k), row 0 and column 0 the oldest, of the
// window whose newest pixel was presented LAT enabled cycles earlier.
// SYM = 0: every tap its own multiply, N^2 of them; LAT = 4 + clog2(N*N).
// SYM = 1: K mirror-symmetric in both axes (K[j][k] = K[N-1-j][k] = K[j][N-1-k], as a
// Gaussian is), folded before the multiplies as one would build a symmetric FIR: each
// column's rows j and N-1-j summed once as the column arrives (a registered adder), the
// window kept as H = (N+1)/2 rows of those 9-bit sums, then columns k and N-1-k summed (a
// registered adder), so that the H x H taps K[j][k] (j, k < H) take H^2 = ceil(N/2)^2
// multiplies; LAT = 6 + clog2(H*H).
// PROG = 0: K[j][k] = sum_r U_r[j] * V_r[k] from the parameters (conv_factored's
// format); with SYM = 1 elaboration fails unless that K is mirror-symmetric. PROG = 1:
// coefficient registers of KW bits loaded through the coef port one tap a cycle
// (independent of ce): SYM = 0: N^2 of them, tap K[j][k] at address j*N + k; SYM = 1: H^2
// of them, tap K[j][k] (j, k < H; it stands for its mirror images too) at j*H + k.
module conv_naive #(
    parameter integer N         = 5,       // kernel side, odd, 3 ..= 31
    parameter integer RANK      = 1,       // separable terms of K (PROG = 0), 1 ..= 4
    parameter integer TW        = 12,      // bits of the U, V taps (signed)
    parameter integer KW        = 2 * TW,  // bits of a kernel tap K[j][k] (signed), <= 32
    parameter integer PROG      = 0,       // 0: constant taps from U, V; 1: registers
    parameter integer SYM       = 0,       // 1: K mirror-symmetric, folded (above)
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
    localparam integer H   = (N + 1) / 2;              // SYM = 1: taps per axis
    localparam integer NM  = (SYM != 0) ? H * H : N * N;  // multiplies
    localparam integer SBW = (SYM != 0) ? 10 : 8;      // the multiplied pixel (sum) bits
    localparam integer PW  = KW + SBW;                 // pixel (sum) x tap, exact
    localparam integer TOW = PW + clog2(NM);           // the sum

    initial begin
        if (N < 3 || N > 31 || N % 2 != 1 || RANK < 1 || RANK > 4 || TW < 2 || TW > 18
            || KW < 2 || KW > 32 || (PROG != 0 && PROG != 1) || (SYM != 0 && SYM != 1)
            || OW < TOW) begin
            $error("conv_naive: N odd in 3..31, RANK 1..4, TW 2..18, KW 2..32, PROG 0/1, SYM 0/1, OW >= %0d (instance %m)", TOW);
            $finish;
        end
        if (SYM == 1 && PROG == 0 && mirrored(N) == 0) begin
            $error("conv_naive: SYM = 1 needs a kernel K = sum_r U_r (x) V_r with K[j][k] = K[N-1-j][k] = K[j][N-1-k]; these U, V do not give one (instance %m)");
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

    // K equals its mirror images in both axes (SYM = 1 with constant taps)
    function integer mirrored(input integer n);
        reg [N*N*KW-1:0] kf;
        integer j, k;
        begin
            kf = kernel(n);
            mirrored = 1;
            for (j = 0; j < n; j = j + 1)
                for (k = 0; k < n; k = k + 1)
                    if (kf[(j*n + k)*KW +: KW] != kf[((n-1-j)*n + k)*KW +: KW]
                        || kf[(j*n + k)*KW +: KW] != kf[(j*n + n-1-k)*KW +: KW])
                        mirrored = 0;
        end
    endfunction
    // the multiplied taps: SYM = 0 all of K; SYM = 1 its H x H quadrant, (j, k) at j*H + k
    function [NM*KW-1:0] taps(input integer n);
        reg [N*N*KW-1:0] kf;
        integer j, k;
        begin
            kf = kernel(n);
            taps = 0;
            if (SYM == 0) taps = kf[NM*KW-1:0];
            else
                for (j = 0; j < H; j = j + 1)
                    for (k = 0; k < H; k = k + 1)
                        taps[(j*H + k)*KW +: KW] = kf[(j*n + k)*KW +: KW];
        end
    endfunction

    // ------------------------------------------------ taps
    wire [NM*KW-1:0] kc;
    genvar a, j, k;
    generate
        if (PROG != 0) begin : g_prog
            reg [NM*KW-1:0] kr;
            for (a = 0; a < NM; a = a + 1) begin : g_tap
                localparam [9:0] AK = a;
                always @(posedge clk) begin
                    if (coef_we && coef_addr == AK) kr[a*KW +: KW] <= coef_data;
                end
            end
            assign kc = kr;
        end else begin : g_const
            assign kc = taps(N);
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

    // the pixels of the newest column, row j (0 oldest) of the window
    wire [N*8-1:0] cur;
    generate
        for (j = 0; j < N; j = j + 1) begin : g_cur
            if (j == N - 1) begin : g_new
                assign cur[j*8 +: 8] = p2;
            end else begin : g_old
                assign cur[j*8 +: 8] = colr[(N-2-j)*8 +: 8];
            end
        end
    endgenerate

    // the products m, NM of PW bits, each registered (DSP48 M register)
    reg [NM*PW-1:0] m;
    integer t;
    generate
        if (SYM == 0) begin : g_full
            // the N x N window: pixel (j, k) at (j*N + k)*8, column k (N-1 newest)
            wire [N*N*8-1:0] win;
            for (j = 0; j < N; j = j + 1) begin : g_wr
                reg [7:0] sr [0:N-2];  // sr[0] one slot back
                integer q;
                always @(posedge clk) begin
                    if (ce) begin
                        sr[0] <= cur[j*8 +: 8];
                        for (q = 1; q < N - 1; q = q + 1) sr[q] <= sr[q-1];
                    end
                end
                for (k = 0; k < N - 1; k = k + 1) begin : g_wc
                    assign win[(j*N + k)*8 +: 8] = sr[N-2-k];
                end
                assign win[(j*N + N - 1)*8 +: 8] = cur[j*8 +: 8];
            end
            always @(posedge clk) begin
                if (ce) begin
                    for (t = 0; t < NM; t = t + 1)
                        m[t*PW +: PW] <= $signed({1'b0, win[t*8 +: 8]}) * $signed(kc[t*KW +: KW]);
                end
            end
        end else begin : g_sym
            // rows j and N-1-j of the newest column summed (row H-1, the centre, alone)
            reg [H*9-1:0] vf;
            always @(posedge clk) begin
                if (ce) begin
                    for (t = 0; t < H - 1; t = t + 1)
                        vf[t*9 +: 9] <= {1'b0, cur[t*8 +: 8]} + {1'b0, cur[(N-1-t)*8 +: 8]};
                    vf[(H-1)*9 +: 9] <= {1'b0, cur[(H-1)*8 +: 8]};
                end
            end
            // the H x N window of row sums; then columns k and N-1-k summed (column H-1,
            // the centre, alone): hf[(j*H + k)*10 +: 10] multiplies tap K[j][k]
            wire [H*H*10-1:0] hf;
            for (j = 0; j < H; j = j + 1) begin : g_wr
                wire [N*9-1:0] w;  // column k (N-1 newest) at k*9
                reg  [8:0] sr [0:N-2];
                reg  [H*10-1:0] hr;
                integer q;
                always @(posedge clk) begin
                    if (ce) begin
                        sr[0] <= vf[j*9 +: 9];
                        for (q = 1; q < N - 1; q = q + 1) sr[q] <= sr[q-1];
                        for (q = 0; q < H - 1; q = q + 1)
                            hr[q*10 +: 10] <= {1'b0, w[q*9 +: 9]} + {1'b0, w[(N-1-q)*9 +: 9]};
                        hr[(H-1)*10 +: 10] <= {1'b0, w[(H-1)*9 +: 9]};
                    end
                end
                for (k = 0; k < N - 1; k = k + 1) begin : g_wc
                    assign w[k*9 +: 9] = sr[N-2-k];
                end
                assign w[(N-1)*9 +: 9] = vf[j*9 +: 9];
                assign hf[j*H*10 +: H*10] = hr;
            end
            always @(posedge clk) begin
                if (ce) begin
                    for (t = 0; t < NM; t = t + 1)
                        m[t*PW +: PW] <= $signed({1'b0, hf[t*10 +: 10]}) * $signed(kc[t*KW +: KW]);
                end
            end
        end
    endgenerate
    wire signed [TOW-1:0] total;
    add_tree #(.COUNT(NM), .IW(PW), .OW(TOW)) tree (.clk(clk), .ce(ce), .in(m), .out(total));
    always @(posedge clk) begin
        if (ce) out <= {{(OW-TOW+1){total[TOW-1]}}, total[TOW-2:0]};
    end
endmodule

`resetall
