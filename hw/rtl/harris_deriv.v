`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_deriv: the 7x7 Sobel derivatives Ix, Iy (SPEC.md §3 row 1) as a factored
// convolution. Both kernels are separable, s (x) d and d (x) s with
// s = [1 6 15 20 15 6 1], d = [-1 -4 -5 0 5 4 1]:
//   1. window accumulator: six line buffers of 8-bit pixels (one 48-bit BRAM word per
//      column) give the 7-pixel column of every slot;
//   2. vertical 1-D pass: vs = s . column, vd = d . column (shift-and-add, no DSP);
//   3. horizontal 1-D pass over a 7-deep shift register: Ix = d . vs, Iy = s . vd.
// 14 constant 1-D taps instead of 2 x 49 for the naive 2-D window. Output slot tags are
// the input tags delayed by LATENCY; the result belongs to the window whose newest pixel
// is that tag's slot (centre 3 columns left and 3 rows up).
module harris_deriv #(
    parameter integer MAX_WIDTH = 2048,  // line-buffer depth in pixels; >= 16
    parameter integer AW        = 11,    // $clog2(MAX_WIDTH)
    parameter integer TAG_W     = 34     // slot tag bits; the low AW bits are the column
) (
    input  wire                    clk,
    input  wire                    rst,
    input  wire                    ce,
    input  wire [7:0]              pix,
    input  wire [TAG_W-1:0]        tag_in,
    output reg  signed [19:0]      ix,      // |Ix| <= 326,400
    output reg  signed [19:0]      iy,
    output wire [TAG_W-1:0]        tag_out
);
    localparam integer LATENCY = 3;  // enabled cycles from pix to ix/iy

    // ---- stage 0: read the column, register the pixel
    wire [47:0] col;
    reg  [7:0]  p1;
    reg  [AW-1:0] a1;
    line_buffer #(.DEPTH(MAX_WIDTH), .WIDTH(48), .AW(AW)) lb (
        .clk(clk), .ce(ce),
        .raddr(tag_in[AW-1:0]), .rdata(col),
        .waddr(a1), .wdata({col[39:0], p1})
    );
    always @(posedge clk) begin
        if (ce) begin
            p1 <= pix;
            a1 <= tag_in[AW-1:0];
        end
    end

    // ---- stage 1: vertical pass. Rows oldest (r0, y-6) to newest (r6, y).
    wire signed [21:0] r0 = $signed({14'd0, col[47:40]});
    wire signed [21:0] r1 = $signed({14'd0, col[39:32]});
    wire signed [21:0] r2 = $signed({14'd0, col[31:24]});
    wire signed [21:0] r3 = $signed({14'd0, col[23:16]});
    wire signed [21:0] r4 = $signed({14'd0, col[15:8]});
    wire signed [21:0] r5 = $signed({14'd0, col[7:0]});
    wire signed [21:0] r6 = $signed({14'd0, p1});
    // s: 1 6 15 20 15 6 1 ; d: -1 -4 -5 0 5 4 1
    wire signed [21:0] vs_c = r0 + ((r1 <<< 2) + (r1 <<< 1)) + ((r2 <<< 4) - r2)
                            + ((r3 <<< 4) + (r3 <<< 2)) + ((r4 <<< 4) - r4)
                            + ((r5 <<< 2) + (r5 <<< 1)) + r6;
    wire signed [21:0] vd_c = (r6 - r0) + ((r5 - r1) <<< 2) + (((r4 - r2) <<< 2) + (r4 - r2));
    reg signed [21:0] vs2, vd2;
    always @(posedge clk) begin
        if (ce) begin
            vs2 <= vs_c;  // 0 ..= 16,320
            vd2 <= vd_c;  // -2,550 ..= 2,550
        end
    end

    // ---- stage 2: horizontal pass over the 7 newest column results
    reg signed [21:0] hs [0:5];
    reg signed [21:0] hd [0:5];
    integer i;
    always @(posedge clk) begin
        if (ce) begin
            hs[0] <= vs2;
            hd[0] <= vd2;
            for (i = 1; i < 6; i = i + 1) begin
                hs[i] <= hs[i-1];
                hd[i] <= hd[i-1];
            end
        end
    end
    // window element e_k is the column k - 6 slots back from the newest (e6 = current)
    wire signed [21:0] s0 = hs[5], s1 = hs[4], s2 = hs[3], s4 = hs[1], s5 = hs[0], s6 = vs2;
    wire signed [21:0] d0 = hd[5], d1 = hd[4], d2 = hd[3], d3 = hd[2], d4 = hd[1], d5 = hd[0], d6 = vd2;
    wire signed [21:0] ix_c = (s6 - s0) + ((s5 - s1) <<< 2) + (((s4 - s2) <<< 2) + (s4 - s2));
    wire signed [21:0] iy_c = d0 + ((d1 <<< 2) + (d1 <<< 1)) + ((d2 <<< 4) - d2)
                            + ((d3 <<< 4) + (d3 <<< 2)) + ((d4 <<< 4) - d4)
                            + ((d5 <<< 2) + (d5 <<< 1)) + d6;
    always @(posedge clk) begin
        if (ce) begin
            ix <= ix_c[19:0];
            iy <= iy_c[19:0];
        end
    end
    wire unused_ok = &{1'b0, ix_c[21:20], iy_c[21:20], hs[2]};

    pipe_delay #(.WIDTH(TAG_W), .DEPTH(LATENCY)) tag_d (
        .clk(clk), .rst(rst), .ce(ce), .din(tag_in), .dout(tag_out)
    );
endmodule

`resetall
