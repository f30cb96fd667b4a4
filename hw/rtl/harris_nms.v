`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_nms: threshold, 5x5 non-max suppression with the spec's raster tie rule, and
// the 3x3 score window of every corner for the sub-pixel fit (SPEC.md §5).
//
// Vertical first: one block RAM keeps the four score rows above the newest one (4 x 32 bits
// a column), so each slot sees its whole 5-row column A..E (rows y-2 .. y+2 of the centre
// row y = yn - 2). The tie rule becomes one comparison per term with the strict ones moved
// by one (integers: q < s iff q + 1 <= s; |score| < 2^31 - 1, SPEC.md §3):
//     V(c) = max(max(A, B) + 1, max(D, E))            per column, rows above and below
//     s wins iff max(V over the 5 columns) <= s, max(L) + 1 <= s, max(Rt) <= s, s > THRESHOLD
// with L, Rt the two centre-row scores left and right of s. Every stage is one
// compare-select (or one adder) between registers, for timing closure.
//   NMS_LOG = 0 (linear): the 5-column maximum of V by a chain of 4 compare-selects.
//   NMS_LOG = 1 (logarithmic): by doubling, pairwise maxima kept in FIFOs of length n/2^i:
//     max of 2, of 4 (the pair and the pair 2 back), of 5 (and V 5 back): 3 compare-selects,
//     then one register so that both builds have the same latency.
// Latency 10 enabled cycles, both builds. The decision in stage 10 belongs to the centre
// 2 slots behind the slot of stage 9, whose tag is 7 columns and 7 rows ahead of the
// centre (score window 5 + NMS window 2).
module harris_nms #(
    parameter integer MAX_WIDTH = 2048,
    parameter integer AW        = 11,
    parameter integer TAG_W     = 34,
    parameter integer NMS_LOG   = 1      // 0: linear chain, 1: logarithmic (doubling)
) (
    input  wire                clk,
    input  wire                rst,        // clears the control bits (corner, tags)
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
    output reg  [9*33-1:0]     win3s,      // f(u, v) + f(0, 0), 33 bits signed, same order:
                                           // the fit's first add, a register before it
    output wire [TAG_W-1:0]    tag_out
);
    localparam integer OFFSET  = 7;   // the centre lies 7 columns and 7 rows behind the tag
    localparam integer MARGIN  = 6;

    initial begin
        if (NMS_LOG != 0 && NMS_LOG != 1) begin
            $error("harris_nms: NMS_LOG must be 0 or 1 (instance %m)");
            $finish;
        end
    end

    function signed [31:0] smax(input signed [31:0] a, input signed [31:0] b);
        smax = (a > b) ? a : b;
    endfunction
    function signed [32:0] add33(input signed [31:0] a, input signed [31:0] b);
        add33 = $signed({a[31], a}) + $signed({b[31], b});
    endfunction

    // ---- stages 1, 2: the column of the newest score, rows yn-1 .. yn-4 (registered read,
    // then a fabric register, so that no logic follows the block RAM's clock-to-out)
    localparam integer LBW = 4 * 32;
    (* ram_style = "block" *)
    reg  [LBW-1:0] mem [0:MAX_WIDTH-1];
    reg  [LBW-1:0] rd1, col2;
    reg  signed [31:0] e1, e2;
    always @(posedge clk) begin
        if (ce) begin
            rd1  <= mem[tag_in[AW-1:0]];
            col2 <= rd1;
            e1   <= score;
            e2   <= e1;
        end
    end
    // column word: [31:0] S(yn-1) = D, [63:32] S(yn-2) = C, [95:64] S(yn-3) = B, [127:96] A
    wire signed [31:0] cd = col2[31:0];
    wire signed [31:0] cc = col2[63:32];
    wire signed [31:0] cb = col2[95:64];
    wire signed [31:0] ca = col2[127:96];

    // the tag: its control bits (live, fin) reset, its position in shift registers
    wire [TAG_W-1:32] ctl9, ctl10;
    wire [31:0]       tag2, tag8, tag9, tag10;
    pipe_delay #(.WIDTH(TAG_W-32), .DEPTH(9)) ctl_d9 (
        .clk(clk), .rst(rst), .ce(ce), .din(tag_in[TAG_W-1:32]), .dout(ctl9)
    );
    pipe_delay #(.WIDTH(TAG_W-32), .DEPTH(1)) ctl_d10 (
        .clk(clk), .rst(rst), .ce(ce), .din(ctl9), .dout(ctl10)
    );
    pipe_shift #(.WIDTH(32), .DEPTH(2)) tag_d2 (.clk(clk), .ce(ce), .din(tag_in[31:0]), .dout(tag2));

    // ---- stage 3: write the column back one row down; the pair maxima above and below
    reg  [AW-1:0]  wa3;
    reg  [LBW-1:0] wd3;
    reg  signed [31:0] ab3, de3, b3, c3, d3;
    always @(posedge clk) begin
        if (ce) begin
            wa3 <= tag2[AW-1:0];
            wd3 <= {cb, cc, cd, e2};
            ab3 <= smax(ca, cb);
            de3 <= smax(cd, e2);
            b3  <= cb;
            c3  <= cc;
            d3  <= cd;
        end
    end
    always @(posedge clk) begin
        if (ce) mem[wa3] <= wd3;
    end

    // ---- stage 4: the strict rows moved by one; stage 5: V
    reg signed [31:0] ab4, de4, b4, c4, d4;
    reg signed [31:0] v5, b5, c5, d5;
    always @(posedge clk) begin
        if (ce) begin
            ab4 <= ab3 + 32'sd1;
            de4 <= de3;
            b4 <= b3; c4 <= c3; d4 <= d3;
            v5 <= smax(ab4, de4);
            b5 <= b4; c5 <= c4; d5 <= d4;
        end
    end

    // ---- stages 6..9: the 5-column maximum of V; the centre row around the centre
    // vsh[k], bsh[k], csh[k], dsh[k]: the value k + 1 slots behind stage 5
    reg signed [31:0] vsh [0:6];
    reg signed [31:0] bsh [0:6];
    reg signed [31:0] csh [0:6];
    reg signed [31:0] dsh [0:6];
    integer k;
    always @(posedge clk) begin
        if (ce) begin
            vsh[0] <= v5; bsh[0] <= b5; csh[0] <= c5; dsh[0] <= d5;
            for (k = 1; k < 7; k = k + 1) begin
                vsh[k] <= vsh[k-1];
                bsh[k] <= bsh[k-1];
                csh[k] <= csh[k-1];
                dsh[k] <= dsh[k-1];
            end
        end
    end
    // hmax (stage 9): max of V over the 5 columns 4..8 slots behind stage 5, centre 6
    reg signed [31:0] hmax;
    generate
        if (NMS_LOG != 0) begin : g_hlog
            reg signed [31:0] m1, m2, m3;
            reg signed [31:0] m1d [0:1];  // FIFO of length n/2^1
            always @(posedge clk) begin
                if (ce) begin
                    m1     <= smax(v5, vsh[0]);        // V 1..2 behind (at stage 6)
                    m1d[0] <= m1;
                    m1d[1] <= m1d[0];
                    m2     <= smax(m1, m1d[1]);        // 2..5
                    m3     <= smax(m2, vsh[5]);        // 3..7
                    hmax   <= m3;                      // 4..8
                end
            end
        end else begin : g_hlin
            reg signed [31:0] g1, g2, g3;
            always @(posedge clk) begin
                if (ce) begin
                    g1   <= smax(v5, vsh[0]);          // 1..2
                    g2   <= smax(g1, vsh[2]);          // 2..4
                    g3   <= smax(g2, vsh[4]);          // 3..6
                    hmax <= smax(g3, vsh[6]);          // 4..8
                end
            end
        end
    endgenerate

    // centre row at stage 9: s 6 slots behind stage 5, L 7..8, Rt 4..5. The centre's
    // position is formed at stage 8 from the tag of stage 7 (x - 5, y - 5, whether it wraps
    // to the previous row, both candidates), and its region test at stage 9 from those
    // registers, so that no carry chain follows another (hw/synth/timing.sh)
    wire [31:0] tag7;
    pipe_delay #(.WIDTH(32), .DEPTH(5), .RST_BITS(0)) tag_d7 (
        .clk(clk), .rst(rst), .ce(ce), .din(tag2), .dout(tag7)
    );
    pipe_shift #(.WIDTH(32), .DEPTH(1)) tag_d8 (.clk(clk), .ce(ce), .din(tag7), .dout(tag8));
    localparam integer LIM_I = MARGIN + 1;
    localparam signed [17:0] OFF18 = OFFSET[17:0];
    localparam signed [17:0] LIM18 = LIM_I[17:0];
    localparam signed [17:0] MAR18 = MARGIN[17:0];
    reg  signed [17:0] xs8, ys8, xw8, ym8, wlim8, hlim8;
    reg                wrap8;
    always @(posedge clk) begin
        if (ce) begin
            xs8   <= $signed({2'b00, tag7[15:0]}) - OFF18;
            ys8   <= $signed({2'b00, tag7[31:16]}) - OFF18;
            xw8   <= $signed({2'b00, tag7[15:0]}) - OFF18 + $signed({2'b00, width});
            ym8   <= $signed({2'b00, tag7[31:16]}) - OFF18 - 18'sd1;
            wrap8 <= tag7[15:0] < OFFSET[15:0];
            wlim8 <= $signed({2'b00, width}) - LIM18;
            hlim8 <= $signed({2'b00, height}) - LIM18;
        end
    end
    // the region tests of both candidates side by side, then the select
    wire gx_s = xs8 >= MAR18 && xs8 <= wlim8;
    wire gx_w = xw8 >= MAR18 && xw8 <= wlim8;
    wire gy_s = ys8 >= MAR18 && ys8 <= hlim8;
    wire gy_m = ym8 >= MAR18 && ym8 <= hlim8;
    reg  signed [31:0] s9, l9, r9;
    reg  signed [17:0] ccx9, ccy9;
    reg                gx9, gy9;   // the centre lies in the region's columns, rows
    always @(posedge clk) begin
        if (ce) begin
            s9    <= csh[4];
            l9    <= smax(csh[5], csh[6]);
            r9    <= smax(csh[2], csh[3]);
            ccx9  <= wrap8 ? xw8 : xs8;
            ccy9  <= wrap8 ? ym8 : ys8;
            gx9   <= wrap8 ? gx_w : gx_s;
            gy9   <= wrap8 ? gy_m : gy_s;
        end
    end
    pipe_shift #(.WIDTH(32), .DEPTH(1)) tag_d9 (.clk(clk), .ce(ce), .din(tag8), .dout(tag9));

    // ---- stage 10: the decision, the fit window
    wire in_region = ctl9[33] && gx9 && gy9;
    wire over_thr  = $signed({s9[31], s9}) > $signed({1'b0, threshold});
    wire win       = in_region && over_thr && (hmax <= s9) && (l9 < s9) && (r9 <= s9);
    always @(posedge clk) begin
        if (rst) begin
            corner <= 1'b0;
        end else if (ce) begin
            corner <= win;
        end
    end
    always @(posedge clk) begin
        if (ce) begin
            cx     <= ccx9[15:0];
            cy     <= ccy9[15:0];
            cscore <= s9;
            win3   <= {dsh[4], dsh[5], dsh[6], csh[4], csh[5], csh[6], bsh[4], bsh[5], bsh[6]};
            win3s  <= {add33(dsh[4], csh[5]), add33(dsh[5], csh[5]), add33(dsh[6], csh[5]),
                       add33(csh[4], csh[5]), add33(csh[5], csh[5]), add33(csh[6], csh[5]),
                       add33(bsh[4], csh[5]), add33(bsh[5], csh[5]), add33(bsh[6], csh[5])};
        end
    end
    wire unused_c = &{1'b0, ccx9[17:16], ccy9[17:16], ctl9[32], csh[0], csh[1], bsh[0], bsh[1],
                      bsh[2], bsh[3], dsh[0], dsh[1], dsh[2], dsh[3], vsh[1], vsh[3]};

    pipe_shift #(.WIDTH(32), .DEPTH(1)) tag_d10 (.clk(clk), .ce(ce), .din(tag9), .dout(tag10));
    assign tag_out = {ctl10, tag10};
endmodule

`resetall
