`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_smooth: the horizontal 1-D pass of the 5x5 binomial smoothing and the rounding
// S = rsym(sum, 15) (SPEC.md §3 row 3). The vertical pass (and the products, after the
// line buffer of G) is harris_products'; here a 4-deep shift register of its column sums
// and a registered adder tree, w = [1 4 6 4 1]: the symmetric pairs and 6 v2 first, then
// their sum, then the rounding. The result belongs to the window whose
// newest column sum is the output tag's slot (centre 2 columns left, 2 rows up).
module harris_smooth #(
    parameter integer TAG_W = 34  // slot tag bits; the top 2 are the control bits
) (
    input  wire                clk,
    input  wire                rst,
    input  wire                ce,
    input  wire [35:0]         vxx,   // vertical sums, harris_products
    input  wire [35:0]         vyy,
    input  wire signed [35:0]  vxy,
    input  wire [TAG_W-1:0]    tag_in,
    output reg  [23:0]         sxx,   // <= 13,004,500
    output reg  [23:0]         syy,
    output reg  signed [24:0]  sxy,
    output wire [TAG_W-1:0]    tag_out
);
`include "harris_latency.vh"
    localparam integer LATENCY = LATENCY_SMOOTH, SW = 41;  // pairs, sum, rounding; |sum| < 256 * 2^31

    wire signed [SW-1:0] v [0:2];
    assign v[0] = $signed({5'd0, vxx});
    assign v[1] = $signed({5'd0, vyy});
    assign v[2] = {{5{vxy[35]}}, vxy};

    wire signed [24:0] s [0:2];
    genvar c;
    generate
        for (c = 0; c < 3; c = c + 1) begin : g_ch
            reg signed [SW-1:0] h [0:3];  // column sums, h[0] the previous slot
            integer i;
            always @(posedge clk) begin
                if (ce) begin
                    h[0] <= v[c];
                    for (i = 1; i < 4; i = i + 1) h[i] <= h[i-1];
                end
            end
            reg signed [SW-1:0] pa, pb, pc, t;
            always @(posedge clk) begin
                if (ce) begin
                    pa <= h[3] + v[c];                // w = 1, 1
                    pb <= h[2] + h[0];                // w = 4, 4
                    pc <= (h[1] <<< 2) + (h[1] <<< 1); // w = 6
                    t  <= pa + (pb <<< 2) + pc;
                end
            end
            // rsym(t, 15) = sign(t) * ((|t| + 2^14) >> 15) = (t + 2^14 - 1 + [t >= 0]) >>> 15
            // (for t < 0: -((-t + 2^14) >> 15) = ceil((t - 2^14) / 2^15)), one adder;
            // |S| < 2^24 by the bounds of §3
            wire signed [SW-1:0] tr = t + 41'sd16383 + $signed({40'd0, ~t[SW-1]});
            assign s[c] = tr[39:15];
            wire unused_t = &{1'b0, tr[SW-1], tr[14:0]};
        end
    endgenerate

    always @(posedge clk) begin
        if (ce) begin
            sxx <= s[0][23:0];
            syy <= s[1][23:0];
            sxy <= s[2];
        end
    end
    wire unused_ok = &{1'b0, s[0][24], s[1][24]};

    pipe_delay #(.WIDTH(TAG_W), .DEPTH(LATENCY), .RST_BITS(2)) tag_d (
        .clk(clk), .rst(rst), .ce(ce), .din(tag_in), .dout(tag_out)
    );
endmodule

`resetall
