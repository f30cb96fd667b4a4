`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_score: R = Sxx*Syy - Sxy^2 - floor(k*T^2 / 2^16), T = Sxx + Syy,
// score = floor(R / 2^17) (SPEC.md §3 row 4), zero outside the scored region
// 5 <= x < W-5, 5 <= y < H-5 (§2), so that the NMS window sees exactly the model's score map.
// Every wide multiply is split into DSP48E1-sized pieces (25-bit signed A, 18-bit signed
// B), each with its A/B, M and P registers, and the pieces are summed by registered
// adders of at most two operands' depth:
//   Sxx*Syy = Sxx*Syy[16:0] + (Sxx*Syy[23:17] << 17)                2 DSP
//   Sxy^2   = Sxy*Sxy[16:0] + (Sxy*Sxy[24:17] << 17)  (signed high)  2 DSP
//   T^2     = 4a^2 + b(4a + 1), T = 2a + b (T < 2^25 does not fit A), a^2 as above  2 DSP
//   k*T^2   = k*T^2[23:0] + (k*T^2[47:24] << 24) + (k*T^2[49:48] << 48)  2 DSP + adder
// all exact (no bit is dropped before the final shifts).
module harris_score #(
    parameter integer TAG_W = 34  // slot tag: [15:0] column, [31:16] row, [32] fin, [33] live
) (
    input  wire                clk,
    input  wire                rst,
    input  wire                ce,
    input  wire [15:0]         height,   // latched HEIGHT
    input  wire [13:0]         k,        // latched K, Q0.16, <= 16383
    input  wire [23:0]         sxx,
    input  wire [23:0]         syy,
    input  wire signed [24:0]  sxy,
    input  wire [TAG_W-1:0]    tag_in,
    output reg  signed [31:0]  score,
    output wire [TAG_W-1:0]    tag_out
);
`include "harris_latency.vh"
    localparam integer LATENCY = LATENCY_SCORE;
    // The smoothed moments of a slot belong to the centre 5 columns left, 5 rows up
    // (3 for the derivative, 2 for the smoothing window) of that slot.
    localparam integer OFFSET = 5, MARGIN = 5;

    // ---- 1: operand registers (the DSPs' A/B registers) and T
    reg signed [24:0] ac_a, ac_a2, bb_a, bb_a2;
    reg signed [17:0] ac_bl, bb_bl;
    reg signed [7:0]  ac_bh, bb_bh;
    reg        [24:0] t1;
    always @(posedge clk) begin
        if (ce) begin
            ac_a  <= $signed({1'b0, sxx});
            ac_a2 <= $signed({1'b0, sxx});
            ac_bl <= $signed({1'b0, syy[16:0]});
            ac_bh <= $signed({1'b0, syy[23:17]});
            bb_a  <= sxy;
            bb_a2 <= sxy;
            bb_bl <= $signed({1'b0, sxy[16:0]});
            bb_bh <= sxy[24:17];
            t1    <= {1'b0, sxx} + {1'b0, syy};
        end
    end

    // ---- 2, 3: M and P registers of Sxx*Syy and Sxy^2; A/B and M of a^2
    reg signed [42:0] ac_ml, ac_pl, bb_ml, bb_pl;
    reg signed [32:0] ac_mh, ac_ph, bb_mh, bb_ph;
    reg signed [24:0] tt_a, tt_a2;
    reg signed [17:0] tt_bl;
    reg signed [7:0]  tt_bh;
    reg        [23:0] ta2, ta3, ta4;        // a = T >> 1, delayed for b(4a + 1)
    reg               tb2, tb3, tb4;        // b = T & 1
    reg        [25:0] tba5;                 // b(4a + 1), registered: its select off the adder
    reg signed [42:0] tt_ml, tt_pl;
    reg signed [32:0] tt_mh, tt_ph;
    always @(posedge clk) begin
        if (ce) begin
            ac_ml <= ac_a * ac_bl;
            ac_mh <= ac_a2 * ac_bh;
            bb_ml <= bb_a * bb_bl;
            bb_mh <= bb_a2 * bb_bh;
            ac_pl <= ac_ml;
            ac_ph <= ac_mh;
            bb_pl <= bb_ml;
            bb_ph <= bb_mh;
            tt_a  <= $signed({1'b0, t1[24:1]});
            tt_a2 <= $signed({1'b0, t1[24:1]});
            tt_bl <= $signed({1'b0, t1[17:1]});
            tt_bh <= $signed({1'b0, t1[24:18]});
            ta2   <= t1[24:1];
            tb2   <= t1[0];
            ta3   <= ta2;
            tb3   <= tb2;
            ta4   <= ta3;
            tb4   <= tb3;
            tba5  <= tb4 ? {ta4, 2'b01} : 26'd0;
            tt_ml <= tt_a * tt_bl;
            tt_mh <= tt_a2 * tt_bh;
            tt_pl <= tt_ml;
            tt_ph <= tt_mh;
        end
    end

    // ---- 4..6: recombine: Sxx*Syy, Sxy^2, det; a^2, T^2
    reg        [47:0] ac;           // < 2^48
    reg        [47:0] bb;           // Sxy^2 < 2^48
    reg signed [49:0] det;
    reg        [47:0] asq;          // a^2 < 2^48
    reg        [49:0] tt;           // T^2 < 2^50
    wire signed [49:0] ac_s = {{7{ac_pl[42]}}, ac_pl} + {ac_ph, 17'd0};
    wire signed [49:0] bb_s = {{7{bb_pl[42]}}, bb_pl} + {bb_ph, 17'd0};
    wire signed [49:0] asq_s = {{7{tt_pl[42]}}, tt_pl} + {tt_ph, 17'd0};
    always @(posedge clk) begin
        if (ce) begin
            ac  <= ac_s[47:0];
            bb  <= bb_s[47:0];
            det <= $signed({2'b00, ac}) - $signed({2'b00, bb});
            asq <= asq_s[47:0];
            tt  <= {asq, 2'b00} + {24'd0, tba5};
        end
    end
    wire unused_s = &{1'b0, ac_s[49:48], bb_s[49:48], asq_s[49:48]};

    // ---- 7..9: k*T^2: A/B, M, P of the two 24-bit pieces; k*T^2[49:48] in fabric
    reg signed [24:0] kt_a0, kt_a1;
    reg signed [17:0] kt_b0, kt_b1;
    reg        [15:0] kc2, kc2_8, kc2_9;  // k * T^2[49:48] < 2^16
    reg signed [42:0] kt_m0, kt_m1, kt_p0, kt_p1;
    always @(posedge clk) begin
        if (ce) begin
            kt_a0 <= $signed({1'b0, tt[23:0]});
            kt_a1 <= $signed({1'b0, tt[47:24]});
            kt_b0 <= $signed({4'd0, k});
            kt_b1 <= $signed({4'd0, k});
            kc2   <= (tt[48] ? {2'd0, k} : 16'd0) + (tt[49] ? {1'b0, k, 1'b0} : 16'd0);
            kt_m0 <= kt_a0 * kt_b0;
            kt_m1 <= kt_a1 * kt_b1;
            kc2_8 <= kc2;
            kt_p0 <= kt_m0;
            kt_p1 <= kt_m1;
            kc2_9 <= kc2_8;
        end
    end

    // det waits for k*T^2 (stage 6 to 10)
    wire signed [49:0] det10;
    pipe_delay #(.WIDTH(50), .DEPTH(4), .RST_BITS(0)) det_d (
        .clk(clk), .rst(rst), .ce(ce), .din(det), .dout(det10)
    );

    // ---- 10: floor(k*T^2 / 2^16) = (p0 + (p1 << 24) + (kc2 << 48)) >> 16, < 2^48
    reg [47:0] ktt;
    reg signed [49:0] detq;
    wire [39:0] kt_hi = {26'd0, kt_p0[37:24]} + kt_p1[39:0] + {kc2_9, 24'd0};
    always @(posedge clk) begin
        if (ce) begin
            ktt <= {kt_hi, kt_p0[23:16]};
            detq <= det10;
        end
    end
    wire unused_k = &{1'b0, kt_p0[42:38], kt_p0[15:0], kt_p1[42:40]};

    // ---- 11: R, the shift, the region mask. The region test is registered at stage 10
    // from the tag of stage 9 (its compares off the score's path; HEIGHT is the frame's,
    // latched while no slot advances)
    wire [TAG_W-1:0] tag1x, tag2;
    pipe_delay #(.WIDTH(TAG_W), .DEPTH(LATENCY - 2), .RST_BITS(2)) tag_d1 (
        .clk(clk), .rst(rst), .ce(ce), .din(tag_in), .dout(tag1x)
    );
    pipe_delay #(.WIDTH(TAG_W), .DEPTH(1), .RST_BITS(2)) tag_d2 (
        .clk(clk), .rst(rst), .ce(ce), .din(tag1x), .dout(tag2)
    );
    wire [15:0] xn = tag1x[15:0];
    wire [15:0] yn = tag1x[31:16];
    // centre = slot - OFFSET; a slot with xn < OFFSET has its centre at the right end of
    // the previous row, which lies outside the region (x >= W - MARGIN) anyway.
    localparam integer LO_I = OFFSET + MARGIN;
    localparam [15:0] LO = LO_I[15:0];
    reg in_region;   // tag2's slot is in the region
    always @(posedge clk) begin
        if (rst) in_region <= 1'b0;
        else if (ce) in_region <= tag1x[33] && (xn >= LO) && (yn >= LO) && (yn < height);
    end
    wire signed [50:0] r = $signed({detq[49], detq}) - $signed({3'd0, ktt});
    wire signed [50:0] q = r >>> 17;
    always @(posedge clk) begin
        // the mask as the word's synchronous reset: one LUT (ce_dp & !in_region, both
        // registers) on its 32 R pins instead of a mask LUT a bit
        if (ce) begin
            if (!in_region) score <= 32'd0;
            else score <= q[31:0];
        end
    end
    wire unused_ok = &{1'b0, q[50:32], tag1x[32], tag2[32]};

    pipe_delay #(.WIDTH(TAG_W), .DEPTH(1), .RST_BITS(2)) tag_d3 (
        .clk(clk), .rst(rst), .ce(ce), .din(tag2), .dout(tag_out)
    );
endmodule

`resetall
