`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_score: R = Sxx*Syy - Sxy^2 - floor(k*(Sxx+Syy)^2 / 2^16), score = floor(R / 2^17)
// (SPEC.md §3 row 4), zero outside the scored region 5 <= x < W-5, 5 <= y < H-5 (§2),
// so that the NMS window sees exactly the model's score map. Five pipeline stages: the
// three 25x25 products and their output registers, k*T^2 and the determinant and their
// output registers, then R and the shift.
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
    localparam integer LATENCY = 5;
    // The smoothed moments of a slot belong to the centre 5 columns left, 5 rows up
    // (3 for the derivative, 2 for the smoothing window) of that slot.
    localparam integer OFFSET = 5;
    localparam integer MARGIN = 5;

    // ---- stage 0: products
    wire [24:0] t = {1'b0, sxx} + {1'b0, syy};
    reg  [47:0] ac0, ac;
    reg  [49:0] bb0, bb;
    reg  [49:0] tt0, tt;
    wire signed [49:0] bsq = sxy * sxy;
    always @(posedge clk) begin
        if (ce) begin
            ac0 <= sxx * syy;
            bb0 <= bsq;
            tt0 <= t * t;
            ac <= ac0;
            bb <= bb0;
            tt <= tt0;
        end
    end

    // ---- stage 1: k*T^2 >> 16 and the determinant
    wire [63:0] ktt_full = {50'd0, k} * {14'd0, tt};
    reg  [47:0] ktt0, ktt;
    reg  signed [50:0] det0, det;
    always @(posedge clk) begin
        if (ce) begin
            ktt0 <= ktt_full[63:16];
            det0 <= $signed({3'b000, ac}) - $signed({1'b0, bb});
            ktt <= ktt0;
            det <= det0;
        end
    end

    // ---- stage 2: R, the shift, the region mask
    wire [TAG_W-1:0] tag2;
    pipe_delay #(.WIDTH(TAG_W), .DEPTH(LATENCY - 1)) tag_d2 (
        .clk(clk), .rst(rst), .ce(ce), .din(tag_in), .dout(tag2)
    );
    wire [15:0] xn = tag2[15:0];
    wire [15:0] yn = tag2[31:16];
    // centre = slot - OFFSET; a slot with xn < OFFSET has its centre at the right end of
    // the previous row, which lies outside the region (x >= W - MARGIN) anyway.
    localparam integer LO_I = OFFSET + MARGIN;
    localparam [15:0] LO = LO_I[15:0];
    wire in_region = tag2[33] && (xn >= LO) && (yn >= LO) && (yn < height);
    wire signed [51:0] r = $signed({det[50], det}) - $signed({4'd0, ktt});
    wire signed [51:0] q = r >>> 17;
    always @(posedge clk) begin
        if (ce) score <= in_region ? q[31:0] : 32'sd0;
    end
    wire unused_ok = &{1'b0, ktt_full[15:0], q[51:32], tag2[32]};

    pipe_delay #(.WIDTH(TAG_W), .DEPTH(1)) tag_d3 (
        .clk(clk), .rst(rst), .ce(ce), .din(tag2), .dout(tag_out)
    );
endmodule

`resetall
