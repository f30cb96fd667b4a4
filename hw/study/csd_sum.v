`resetall
`timescale 1ns / 1ps
`default_nettype none

// csd_sum: out = sum_i COEF[i] * in[i] for small constant integer coefficients, without
// multipliers: every coefficient is written in canonical signed digits (7 = 8 - 1,
// 18 = 16 + 2) and each nonzero digit is one shifted word; the words go through a
// registered binary tree (one adder or subtractor a node, the subtraction where a child is
// negative; a node of two negative children adds them and stays negative), and a last
// register negates the root if it is negative. Latency DEPTH enabled cycles (>= the tree's
// levels + 1; the rest are delay registers, so that passes with fewer digits line up).
// Arithmetic is modulo 2^OW: the output is exact whenever the true sum fits OW bits signed
// (or, read as unsigned, OW bits unsigned). Used by forstner_sums (hw/AREA.md).
module csd_sum #(
    parameter integer NI    = 2,      // input words
    parameter integer IW    = 16,     // bits per input word (signed)
    parameter integer OW    = 20,     // output bits (modulo 2^OW), >= IW
    parameter integer DEPTH = 3,      // latency, >= clog2(digits) + 1
    parameter [NI*8-1:0] COEF = {8'sd7, -8'sd3}  // coefficient i (signed 8-bit) at [i*8 +: 8]
) (
    input  wire                 clk,
    input  wire                 ce,
    input  wire [NI*IW-1:0]     in,
    output wire signed [OW-1:0] out
);
    function integer clog2(input integer v);
        integer t;
        begin
            clog2 = 0;
            for (t = v - 1; t > 0; t = t / 2) clog2 = clog2 + 1;
        end
    endfunction

    // the canonical-signed-digit expansion: digit b of |c| is +1, -1 or 0
    function integer coef(input integer i);
        reg [7:0] cv;
        begin
            cv = COEF[i*8 +: 8];
            coef = {{24{cv[7]}}, cv};
        end
    endfunction
    // the number of nonzero digits of input i (0 ..= 5 for |c| <= 128)
    function integer digits(input integer i);
        integer m, bi;
        begin
            digits = 0;
            m = coef(i);
            if (m < 0) m = -m;
            for (bi = 0; bi < 9; bi = bi + 1) begin
                if (m % 2 == 1) begin
                    digits = digits + 1;
                    if (m % 4 == 3) m = m + 1; else m = m - 1;
                end
                m = m / 2;
            end
        end
    endfunction
    function integer total(input integer dummy);
        integer i;
        begin
            total = dummy;
            for (i = 0; i < NI; i = i + 1) total = total + digits(i);
        end
    endfunction
    localparam integer NT = total(0);
    // term t: {negative, shift, input}: bit 31 the sign, [15:8] the shift, [7:0] the input
    function [31:0] term(input integer t);
        integer i, m, bi, n, neg, d;
        begin
            term = 32'd0;
            n = 0;
            for (i = 0; i < NI; i = i + 1) begin
                m = coef(i);
                neg = (m < 0) ? 1 : 0;
                if (m < 0) m = -m;
                for (bi = 0; bi < 9; bi = bi + 1) begin
                    if (m % 2 == 1) begin
                        d = (m % 4 == 3) ? 1 : 0;  // 1: digit -1
                        if (n == t) term = {(neg ^ d) != 0, 15'd0, bi[7:0], i[7:0]};
                        n = n + 1;
                        if (d != 0) m = m + 1; else m = m - 1;
                    end
                    m = m / 2;
                end
            end
        end
    endfunction
    localparam integer LEVELS = clog2(NT);
    function integer words(input integer l);
        words = (NT + (1 << l) - 1) >> l;
    endfunction
    // the sign of every node of level l (bit i: node i is negative)
    function [NT-1:0] signs(input integer l);
        integer k, i, n;
        reg [NT-1:0] sg, nsg;
        begin
            for (i = 0; i < NT; i = i + 1) sg[i] = (term(i) >> 31) != 0;
            n = NT;
            for (k = 1; k <= l; k = k + 1) begin
                nsg = {NT{1'b0}};
                for (i = 0; i < (n + 1) / 2; i = i + 1)
                    nsg[i] = (2 * i + 1 < n) ? (sg[2*i] & sg[2*i+1]) : sg[2*i];
                sg = nsg;
                n = (n + 1) / 2;
            end
            signs = sg;
        end
    endfunction

    initial begin
        if (NI < 1 || NI > 255 || IW < 1 || OW < IW || NT < 1 || DEPTH < LEVELS + 1) begin
            $error("csd_sum: need 1 <= NI <= 255, OW >= IW, a nonzero coefficient, DEPTH >= %0d (instance %m)",
                   LEVELS + 1);
            $finish;
        end
    end

    genvar l, i;
    generate
        for (l = 0; l <= LEVELS; l = l + 1) begin : g_lv
            wire [words(l)*OW-1:0] v;
            if (l == 0) begin : g_in
                for (i = 0; i < NT; i = i + 1) begin : g_term
                    localparam [31:0] T = term(i);
                    localparam integer SRC = T & 255;
                    localparam integer SH = (T >> 8) & 255;
                    wire signed [OW-1:0] x;
                    if (OW > IW) begin : g_sx
                        assign x = {{(OW-IW){in[SRC*IW + IW - 1]}}, in[SRC*IW +: IW]};
                    end else begin : g_eq
                        assign x = in[SRC*IW +: IW];
                    end
                    assign v[i*OW +: OW] = x <<< SH;
                end
            end else begin : g_add
                localparam [NT-1:0] S = signs(l - 1);
                for (i = 0; i < words(l); i = i + 1) begin : g_node
                    reg signed [OW-1:0] s;
                    wire signed [OW-1:0] a = g_lv[l-1].v[(2*i)*OW +: OW];
                    if (2 * i + 1 < words(l - 1)) begin : g_pair
                        wire signed [OW-1:0] b = g_lv[l-1].v[(2*i+1)*OW +: OW];
                        always @(posedge clk) begin
                            if (ce) begin
                                if (S[2*i] == S[2*i+1]) s <= a + b;
                                else if (S[2*i+1]) s <= a - b;
                                else s <= b - a;
                            end
                        end
                    end else begin : g_pass
                        always @(posedge clk) begin
                            if (ce) s <= a;
                        end
                    end
                    assign v[i*OW +: OW] = s;
                end
            end
        end
    endgenerate

    // the root, negated if negative, then the delay to DEPTH
    localparam [NT-1:0] SR = signs(LEVELS);
    wire signed [OW-1:0] root = g_lv[LEVELS].v[0 +: OW];
    reg  signed [OW-1:0] d [0:DEPTH-LEVELS-1];
    integer q;
    always @(posedge clk) begin
        if (ce) begin
            d[0] <= SR[0] ? -root : root;
            for (q = 1; q < DEPTH - LEVELS; q = q + 1) d[q] <= d[q-1];
        end
    end
    assign out = d[DEPTH-LEVELS-1];
    wire unused_in = &{1'b0, in};
endmodule

`resetall
