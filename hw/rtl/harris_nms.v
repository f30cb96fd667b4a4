`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_nms: threshold, 5x5 non-max suppression with the spec's raster tie rule, and
// the 3x3 score window of every corner for the sub-pixel fit (SPEC.md §5).
//
// Factored form: with M(r) the maximum of row r over the 5 window columns, L and Rt the
// maxima of the two pixels left and right of the centre s, s wins iff
//     M(y-2), M(y-1), L < s   and   Rt, M(y+1), M(y+2) <= s   and   s > THRESHOLD.
// The row maxima are computed once, on the incoming score row, and kept in line buffers;
// only the leading edge of the comparison tree is ever computed.
//   NMS_LOG = 0 (factored, O(n)): M over 5 by a chain of 4 comparators; four row maxima
//     in the line buffer, each compared with s.
//   NMS_LOG = 1 (logarithmic, O(log n)): pairwise maxima kept in FIFOs of length n/2^i:
//     m1 = max(s, s-1), m2 = max(m1, m1 delayed 2), M = max(m2, s-4) (3 comparators);
//     vertically V1(r) = max(M(r), M(r-1)) in the line buffer, so that the two rows above
//     and the two below are one value each: 1 comparator and 2 comparisons with s.
// The result belongs to the centre 2 columns left and 2 rows up of the newest score slot.
module harris_nms #(
    parameter integer MAX_WIDTH = 2048,
    parameter integer AW        = 11,
    parameter integer TAG_W     = 34,
    parameter integer NMS_LOG   = 1      // 0: factored (linear), 1: logarithmic
) (
    input  wire                clk,
    input  wire                rst,
    input  wire                ce,
    input  wire [15:0]         width,      // latched WIDTH
    input  wire [15:0]         height,     // latched HEIGHT
    input  wire [31:0]         threshold,  // latched THRESHOLD
    input  wire signed [31:0]  score,
    input  wire [TAG_W-1:0]    tag_in,     // slot of the newest score (score stage's tag)
    output reg                 corner,     // this slot's centre is a corner
    output reg  [15:0]         cx,         // centre column
    output reg  [15:0]         cy,         // centre row
    output reg  signed [31:0]  cscore,
    output reg  [9*32-1:0]     win3,       // 3x3 scores f(u, v) at (v+1)*3 + (u+1)
    output wire [TAG_W-1:0]    tag_out
);
    localparam integer LATENCY = 3;
    // the centre lies 7 slots (3 + 2 + 2) before the slot in each axis
    localparam integer OFFSET = 7;
    localparam integer MARGIN = 6;

    initial begin
        if (NMS_LOG != 0 && NMS_LOG != 1) begin
            $error("harris_nms: NMS_LOG must be 0 or 1 (instance %m)");
            $finish;
        end
    end

    function signed [31:0] smax(input signed [31:0] a, input signed [31:0] b);
        smax = (a > b) ? a : b;
    endfunction

    // ---- horizontal maximum of the 5 newest scores
    reg signed [31:0] sh [0:3];   // previous scores, sh[0] = one slot back
    integer i;
    always @(posedge clk) begin
        if (ce) begin
            sh[0] <= score;
            for (i = 1; i < 4; i = i + 1) sh[i] <= sh[i-1];
        end
    end
    wire signed [31:0] hmax;
    generate
        if (NMS_LOG != 0) begin : g_hlog
            wire signed [31:0] m1 = smax(score, sh[0]);
            reg  signed [31:0] m1d [0:1];  // FIFO of length n/2^1
            always @(posedge clk) begin
                if (ce) begin
                    m1d[0] <= m1;
                    m1d[1] <= m1d[0];
                end
            end
            wire signed [31:0] m2 = smax(m1, m1d[1]);
            assign hmax = smax(m2, sh[3]);
        end else begin : g_hlin
            assign hmax = smax(smax(smax(smax(score, sh[0]), sh[1]), sh[2]), sh[3]);
        end
    endgenerate

    // ---- stage 0: read the column, register the row maximum
    localparam integer LBW = 7 * 32;
    wire [LBW-1:0] col;
    reg  [LBW-1:0] wword;
    reg  signed [31:0] h1, s1;
    reg  [AW-1:0] a1;
    line_buffer #(.DEPTH(MAX_WIDTH), .WIDTH(LBW), .AW(AW)) lb (
        .clk(clk), .ce(ce),
        .raddr(tag_in[AW-1:0]), .rdata(col),
        .waddr(a1), .wdata(wword)
    );
    always @(posedge clk) begin
        if (ce) begin
            h1 <= hmax;
            s1 <= score;
            a1 <= tag_in[AW-1:0];
        end
    end

    // column word: [31:0] S(yn-1), [63:32] S(yn-2), [95:64] S(yn-3), then Q0..Q3
    wire signed [31:0] sr1 = col[31:0];
    wire signed [31:0] sr2 = col[63:32];
    wire signed [31:0] sr3 = col[95:64];
    wire signed [31:0] q0  = col[127:96];
    wire signed [31:0] q1  = col[159:128];
    wire signed [31:0] q2  = col[191:160];
    wire signed [31:0] q3  = col[223:192];

    // ---- stage 1: the vertical part of the window
    reg signed [31:0] above_a, above_b, below_a, below_b;
    generate
        if (NMS_LOG != 0) begin : g_vlog
            // Q0 = M(yn-1), Q1..Q3 = V1(yn-1..yn-3), V1(r) = max(M(r), M(r-1))
            wire signed [31:0] v1 = smax(h1, q0);
            always @(*) wword = {q2, q1, v1, h1, sr2, sr1, s1};
            always @(posedge clk) begin
                if (ce) begin
                    above_a <= q3;   // max(M(y-2), M(y-1))
                    above_b <= q3;
                    below_a <= v1;   // max(M(y+1), M(y+2))
                    below_b <= v1;
                end
            end
        end else begin : g_vlin
            // Q0..Q3 = M(yn-1..yn-4)
            always @(*) wword = {q2, q1, q0, h1, sr2, sr1, s1};
            always @(posedge clk) begin
                if (ce) begin
                    above_a <= q3;   // M(y-2)
                    above_b <= q2;   // M(y-1)
                    below_a <= q0;   // M(y+1)
                    below_b <= h1;   // M(y+2)
                end
            end
        end
    endgenerate
    wire unused_q1 = &{1'b0, q1};

    // score rows around the centre row y = yn - 2, column k slots back at index k
    reg signed [31:0] up  [0:3];   // row y-1
    reg signed [31:0] cen [0:4];   // row y
    reg signed [31:0] dn  [0:3];   // row y+1
    always @(posedge clk) begin
        if (ce) begin
            up[0] <= sr3;
            cen[0] <= sr2;
            dn[0] <= sr1;
            for (i = 1; i < 4; i = i + 1) begin
                up[i] <= up[i-1];
                dn[i] <= dn[i-1];
            end
            for (i = 1; i < 5; i = i + 1) cen[i] <= cen[i-1];
        end
    end
    wire unused_sr = &{1'b0, up[0], dn[0]};

    // ---- stage 2: the decision and the fit terms
    wire [TAG_W-1:0] tag2;
    pipe_delay #(.WIDTH(TAG_W), .DEPTH(LATENCY - 1)) tag_d2 (
        .clk(clk), .rst(rst), .ce(ce), .din(tag_in), .dout(tag2)
    );
    localparam integer LIM_I = MARGIN + 1;
    localparam signed [17:0] OFF18 = OFFSET[17:0];
    localparam signed [17:0] MAR18 = MARGIN[17:0];
    localparam signed [17:0] LIM18 = LIM_I[17:0];
    wire signed [17:0] xs = $signed({2'b00, tag2[15:0]}) - OFF18;
    wire signed [17:0] ys = $signed({2'b00, tag2[31:16]}) - OFF18;
    wire               wrap = xs < 0;
    wire signed [17:0] ccx = wrap ? xs + $signed({2'b00, width}) : xs;
    wire signed [17:0] ccy = wrap ? ys - 18'sd1 : ys;
    wire signed [17:0] wlim = $signed({2'b00, width}) - LIM18;
    wire signed [17:0] hlim = $signed({2'b00, height}) - LIM18;
    wire in_region = tag2[33] && ccx >= MAR18 && ccx <= wlim && ccy >= MAR18 && ccy <= hlim;

    wire signed [31:0] s  = cen[2];
    wire signed [31:0] lm = smax(cen[3], cen[4]);
    wire signed [31:0] rm = smax(cen[0], cen[1]);
    wire above_ok = (NMS_LOG != 0) ? (above_a < s) : (above_a < s && above_b < s);
    wire below_ok = (NMS_LOG != 0) ? (below_a <= s) : (below_a <= s && below_b <= s);
    wire over_thr = $signed({s[31], s}) > $signed({1'b0, threshold});
    wire win = in_region && over_thr && above_ok && below_ok && (lm < s) && (rm <= s);

    always @(posedge clk) begin
        if (rst) begin
            corner <= 1'b0;
        end else if (ce) begin
            corner <= win;
        end
    end
    always @(posedge clk) begin
        if (ce) begin
            cx <= ccx[15:0];
            cy <= ccy[15:0];
            cscore <= s;
            win3 <= {dn[1], dn[2], dn[3], cen[1], cen[2], cen[3], up[1], up[2], up[3]};
        end
    end
    wire unused_c = &{1'b0, ccx[17:16], ccy[17:16], above_b, below_b, tag2[32]};

    pipe_delay #(.WIDTH(TAG_W), .DEPTH(1)) tag_d3 (
        .clk(clk), .rst(rst), .ce(ce), .din(tag2), .dout(tag_out)
    );
endmodule

`resetall
