`resetall
`timescale 1ns / 1ps
`default_nettype none

// nms_slide: the sliding maximum of the L newest values of a stream (one value an enabled
// cycle), for nms_factored's row maxima. out is the maximum of in over the slots LAT ..
// LAT+L-1 enabled cycles back, one compare-select between registers:
//   LOG = 0 (linear): a shift register of the L newest values and a registered max_tree
//     over its taps: L-1 compare-selects, LAT = clog2(L).
//   LOG = 1 (logarithmic): doubling, m_b = max(m_{b-1}, m_{b-1} 2^(b-1) slots back), each
//     level a register (m_b covers 2^b slots); L composed from its bits, high to low, one
//     registered compare-select a set bit, each with the level's value delayed so that it
//     covers the slots just older than the running maximum: floor(log2 L) + popcount(L) - 1
//     compare-selects, LAT the same. The delays are payload shift registers (SRLs).
// L = 1: out = in, LAT = 0. nms_factored computes LAT with the same formula (slide_lat).
module nms_slide #(
    parameter integer L   = 5,
    parameter integer LOG = 1,
    parameter integer W   = 32
) (
    input  wire                clk,
    input  wire                ce,
    input  wire signed [W-1:0] in,
    output wire signed [W-1:0] out
);
    function integer flog2(input integer v);
        integer t;
        begin
            flog2 = 0;
            for (t = v; t > 1; t = t / 2) flog2 = flog2 + 1;
        end
    endfunction
    localparam integer LH = flog2(L);
    // LOG = 1: the delay of level b's term in the composition (0 for the top bit): the
    // running maximum, started by m_LH, covers the slots LH .. hi back; each step adds
    // 2^b older slots and one register
    function integer cdel(input integer b);
        integer c, hi;
        begin
            hi = LH + (1 << LH) - 1;
            for (c = LH - 1; c > b; c = c - 1)
                if (((L >> c) & 1) != 0) hi = hi + (1 << c) + 1;
            cdel = (b < LH && ((L >> b) & 1) != 0) ? hi + 1 - b : 0;
        end
    endfunction
    function integer srlen(input integer b);  // taps of level b: 2^b (next level), cdel(b)
        integer a;
        begin
            a = (b < LH) ? (1 << b) : 0;
            if (cdel(b) > a) a = cdel(b);
            srlen = a;
        end
    endfunction

    initial begin
        if (L < 1 || W < 1 || (LOG != 0 && LOG != 1)) begin
            $error("nms_slide: need L >= 1, W >= 1, LOG 0 or 1 (instance %m)");
            $finish;
        end
    end

    genvar b;
    generate
        if (L == 1) begin : g_one
            assign out = in;
            wire unused_clk = &{1'b0, clk, ce};
        end else if (LOG == 0) begin : g_lin
            reg [W-1:0] sh [1:L-1];  // sh[k]: in k slots back
            integer q;
            always @(posedge clk) begin
                if (ce) begin
                    sh[1] <= in;
                    for (q = 2; q < L; q = q + 1) sh[q] <= sh[q-1];
                end
            end
            wire [L*W-1:0] taps;
            assign taps[0 +: W] = in;
            for (b = 1; b < L; b = b + 1) begin : g_tap
                assign taps[b*W +: W] = sh[b];
            end
            max_tree #(.COUNT(L), .W(W)) tree (.clk(clk), .ce(ce), .in(taps), .out(out));
        end else begin : g_log
            for (b = 0; b <= LH; b = b + 1) begin : g_lv
                wire signed [W-1:0] m;      // max of 2^b slots, b .. b + 2^b - 1 back
                localparam integer SL = srlen(b);
                if (b == 0) begin : g_in
                    assign m = in;
                end else begin : g_up
                    reg signed [W-1:0] r;
                    wire signed [W-1:0] p = g_lv[b-1].m;
                    wire signed [W-1:0] o = g_lv[b-1].g_sr.sr[(1 << (b-1)) - 1];
                    always @(posedge clk) begin
                        if (ce) r <= (p > o) ? p : o;
                    end
                    assign m = r;
                end
                if (SL > 0) begin : g_sr
                    reg signed [W-1:0] sr [0:SL-1];   // sr[k]: m delayed k + 1
                    integer q;
                    always @(posedge clk) begin
                        if (ce) begin
                            sr[0] <= m;
                            for (q = 1; q < SL; q = q + 1) sr[q] <= sr[q-1];
                        end
                    end
                end
            end
            for (b = LH; b >= 0; b = b - 1) begin : g_cmp
                wire signed [W-1:0] acc;
                if (b == LH) begin : g_first
                    assign acc = g_lv[LH].m;
                end else if (((L >> b) & 1) != 0) begin : g_take
                    reg signed [W-1:0] r;
                    wire signed [W-1:0] p = g_cmp[b+1].acc;
                    wire signed [W-1:0] o = g_lv[b].g_sr.sr[cdel(b) - 1];
                    always @(posedge clk) begin
                        if (ce) r <= (p > o) ? p : o;
                    end
                    assign acc = r;
                end else begin : g_skip
                    assign acc = g_cmp[b+1].acc;
                end
            end
            assign out = g_cmp[0].acc;
        end
    endgenerate
endmodule

`resetall
