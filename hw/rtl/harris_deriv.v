`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_deriv: the 7x7 Sobel derivatives Ix, Iy (SPEC.md §3 row 1) as a factored
// convolution. Both kernels are separable, s (x) d and d (x) s with
// s = [1 6 15 20 15 6 1], d = [-1 -4 -5 0 5 4 1]:
//   1. window accumulator: six line buffers of 8-bit pixels (one 48-bit BRAM word per
//      column, read latency 2) give the 7-pixel column of every slot;
//   2. vertical 1-D pass: vs = s . column, vd = d . column, as a registered adder tree
//      (symmetric pairs and their constant taps, then their sum): shift-and-add, no DSP;
//   3. horizontal 1-D pass over a 7-deep shift register, the same two-level tree:
//      Ix = d . vs, Iy = s . vd.
// Every stage is at most two adders deep. Output slot tags are the input tags delayed
// by LATENCY; the result belongs to the window whose newest pixel is that tag's slot
// (centre 3 columns left and 3 rows up).
module harris_deriv #(
    parameter integer MAX_WIDTH = 2048,  // line-buffer depth in pixels; >= 16
    parameter integer AW        = 11,    // $clog2(MAX_WIDTH)
    parameter integer TAG_W     = 34     // slot tag bits; the low AW bits are the column,
                                         // the top 2 (live, fin) are the control bits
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
`include "harris_latency.vh"  // LATENCY_DERIV: line buffer 2, vertical tree 3, horizontal tree 2
    localparam integer LATENCY = LATENCY_DERIV;  // enabled cycles from pix to ix/iy

    // ---- stages 0, 1: read the column (two registers), delay the pixel and the address
    wire [47:0] col;
    reg  [7:0]  p1, p2;
    reg  [AW-1:0] a1, a2;
    line_buffer #(.DEPTH(MAX_WIDTH), .WIDTH(48), .AW(AW), .READ_LATENCY(2)) lb (
        .clk(clk), .ce(ce),
        .raddr(tag_in[AW-1:0]), .rdata(col),
        .waddr(a2), .wdata({col[39:0], p2})
    );
    always @(posedge clk) begin
        if (ce) begin
            p1 <= pix;
            p2 <= p1;
            a1 <= tag_in[AW-1:0];
            a2 <= a1;
        end
    end

    // ---- stages 2..4: vertical pass. Rows oldest (r0, y-6) to newest (r6, y). Stage 2
    // forms the pair sums and differences, stage 3 their weights, stage 4 the sum: one
    // carry chain a stage (hw/synth/timing.sh: 5.85 ns with the weights behind the pairs)
    wire signed [15:0] r0 = $signed({8'd0, col[47:40]});
    wire signed [15:0] r1 = $signed({8'd0, col[39:32]});
    wire signed [15:0] r2 = $signed({8'd0, col[31:24]});
    wire signed [15:0] r3 = $signed({8'd0, col[23:16]});
    wire signed [15:0] r4 = $signed({8'd0, col[15:8]});
    wire signed [15:0] r5 = $signed({8'd0, col[7:0]});
    wire signed [15:0] r6 = $signed({8'd0, p2});
    // s: 1 6 15 20 15 6 1 ; d: -1 -4 -5 0 5 4 1
    reg  signed [15:0] sa_p, sb_p, sc_p, r3_p, da_p, db_p, dc_p;
    always @(posedge clk) begin
        if (ce) begin
            sa_p <= r0 + r6;
            sb_p <= r1 + r5;
            sc_p <= r2 + r4;
            r3_p <= r3;
            da_p <= r6 - r0;
            db_p <= r5 - r1;
            dc_p <= r4 - r2;
        end
    end
    reg  signed [15:0] sa_q, sb_q, sc_q, st_q, da_q, db_q, dc_q;
    always @(posedge clk) begin
        if (ce) begin
            sa_q <= sa_p;
            sb_q <= (sb_p <<< 2) + (sb_p <<< 1);       // 6 (r1 + r5)
            sc_q <= (sc_p <<< 4) - sc_p;               // 15 (r2 + r4)
            st_q <= (r3_p <<< 4) + (r3_p <<< 2);       // 20 r3
            da_q <= da_p;
            db_q <= db_p <<< 2;                        // 4 (r5 - r1)
            dc_q <= (dc_p <<< 2) + dc_p;               // 5 (r4 - r2)
        end
    end
    reg signed [15:0] vs, vd;
    always @(posedge clk) begin
        if (ce) begin
            vs <= (sa_q + sb_q) + (sc_q + st_q);  // 0 ..= 16,320
            vd <= da_q + db_q + dc_q;             // -2,550 ..= 2,550
        end
    end

    // ---- stages 5, 6: horizontal pass over the 7 newest column results
    reg signed [15:0] hs [0:5];
    reg signed [15:0] hd [0:5];
    integer i;
    always @(posedge clk) begin
        if (ce) begin
            hs[0] <= vs;
            hd[0] <= vd;
            for (i = 1; i < 6; i = i + 1) begin
                hs[i] <= hs[i-1];
                hd[i] <= hd[i-1];
            end
        end
    end
    // window element e_k is the column k - 6 slots back from the newest (e6 = current)
    function signed [20:0] sx(input signed [15:0] v);  // sign-extend to the tree width
        sx = {{5{v[15]}}, v};
    endfunction
    wire signed [20:0] s0 = sx(hs[5]), s1 = sx(hs[4]), s2 = sx(hs[3]), s4 = sx(hs[1]),
                       s5 = sx(hs[0]), s6 = sx(vs);
    wire signed [20:0] d0 = sx(hd[5]), d1 = sx(hd[4]), d2 = sx(hd[3]), d3 = sx(hd[2]),
                       d4 = sx(hd[1]), d5 = sx(hd[0]), d6 = sx(vd);
    wire signed [20:0] xc = s4 - s2, yb = d1 + d5, yc = d2 + d4;
    reg  signed [20:0] xa_q, xb_q, xc_q, ya_q, yb_q, yc_q, yt_q;
    always @(posedge clk) begin
        if (ce) begin
            xa_q <= s6 - s0;
            xb_q <= (s5 - s1) <<< 2;
            xc_q <= (xc <<< 2) + xc;
            ya_q <= d0 + d6;
            yb_q <= (yb <<< 2) + (yb <<< 1);
            yc_q <= (yc <<< 4) - yc;
            yt_q <= (d3 <<< 4) + (d3 <<< 2);
        end
    end
    wire signed [20:0] ix_c = xa_q + xb_q + xc_q;
    wire signed [20:0] iy_c = (ya_q + yb_q) + (yc_q + yt_q);
    always @(posedge clk) begin
        if (ce) begin
            ix <= ix_c[19:0];
            iy <= iy_c[19:0];
        end
    end
    wire unused_ok = &{1'b0, ix_c[20], iy_c[20], hs[2]};

    pipe_delay #(.WIDTH(TAG_W), .DEPTH(LATENCY), .RST_BITS(2)) tag_d (
        .clk(clk), .rst(rst), .ce(ce), .din(tag_in), .dout(tag_out)
    );
endmodule

`resetall
