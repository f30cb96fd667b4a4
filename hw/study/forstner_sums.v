`resetall
`timescale 1ns / 1ps
`default_nettype none

// forstner_sums: the streamed window sums of the Förstner corner locator (hw/SPEC.md §5a,
// sim-backend/src/locator.rs `sums_at`), one pixel per clock, for the area study
// (hw/AREA.md). Not part of the core: it measures what the first and largest part of the
// locator costs in the PL. The blend of the 3x3 anchors' sums and the 2x2 solve are not
// here.
//
// Per window centre (x, y), over the 9x9 window u, v = -4..4 with the ring weight
// W(u, v) = p(u)p(v) - q(u)q(v), p = [3 6 7 6 5 6 7 6 3], q = [3 4 0 -3 -5 -3 0 4 3],
// and g = (gx, gy) the 3x3 Sobel (`sobel3`), exact, no rounding:
//   a  = sum W gx^2                       (u32)
//   b  = sum W gx gy                      (s33)
//   c  = sum W gy^2                       (u32)
//   r1 = sum u W gx^2 + sum v W gx gy     (s35)
//   r2 = sum u W gx gy + sum v W gy^2     (s35)
//
// Structure, the paper's factored convolution (as study/conv_factored.v) of a rank-2
// kernel and its two moments:
// - one line buffer of 10 rows of pixels (80 bits a column, as conv_factored's N = 11), so
//   the column of 11 pixels of the slot is at hand: the 9 Sobels of the window's column are
//   recomputed there (vertical [1 2 1] and [-1 0 1], then three columns along the row) and
//   their 27 products gx^2, gx gy, gy^2 are one DSP48E1 multiply each. Holding 8 rows of
//   the products instead would cost 488 bits a column (28 BRAM36 at 2048 columns).
// - ten column passes, per term t in (p, q): t on gx^2, gx gy, gy^2 and v t on gx gy,
//   gy^2. The taps are symmetric (t) or antisymmetric (v t), so the rows v and -v are
//   summed (differenced) first, then the small constant taps are shifts and adds
//   (csd_sum.v: canonical signed digits, a registered adder tree).
// - fourteen row passes over nine-column shift registers of the ten column sums, folded
//   the same way (t and u t), and the p term's sums less the q term's: every output is
//   one csd_sum over the folded column sums (a: 17 shifted words, r1, r2: 31).
// Arithmetic is exact and, in the row passes, modulo 2^(output width): the sums fit
// their widths (SPEC §5a), so the wrap of the intermediate terms cancels.
//
// Framing as conv_factored's: `col` is the column of the slot (0 ..= WIDTH-1, WIDTH >= 11
// for an interior window), no frame or row state inside. The inputs (ce too) pass one
// register first, so that the enable's ~10,000 loads hang off a flip-flop, not the port.
// When `out_valid` is high the outputs have just advanced: they are the sums of the window
// whose newest pixel was presented LAT = 20 enabled cycles earlier (plus the input
// register), and `tag_out` is that pixel's `tag_in`; for the newest pixel at (x, y) the
// window's centre is (x - 5, y - 5), and the sums are the model's when
// 5 <= x - 5 < WIDTH - 5 and 5 <= y - 5 < HEIGHT - 5 (other slots mix the rows and
// columns around the frame's edges).
module forstner_sums #(
    parameter integer MAX_WIDTH = 2048,  // line-buffer depth, pixels
    parameter integer AW        = 11,    // $clog2(MAX_WIDTH)
    parameter integer TAGW      = 1      // bits carried beside the stream (a valid, a position)
) (
    input  wire                 clk,
    input  wire                 ce,
    input  wire [7:0]           pix,
    input  wire [AW-1:0]        col,
    input  wire [TAGW-1:0]      tag_in,
    output wire [TAGW-1:0]      tag_out,
    output reg                  out_valid,  // the outputs advanced at the last edge
    output wire [31:0]          a,
    output wire signed [32:0]   b,
    output wire [31:0]          c,
    output wire signed [34:0]   r1,
    output wire signed [34:0]   r2
);
    localparam integer CDEPTH = 5;   // column csd_sum latency (10 digits: 4 levels + 1)
    localparam integer RDEPTH = 6;   // row csd_sum latency (31 digits: 5 levels + 1)
    localparam integer LAT = 2 + 2 + 2 + 1 + 1 + CDEPTH + 1 + RDEPTH;
    localparam integer PW = 22;      // folded products (s22)
    localparam integer CW = 28;      // column sums (|sum| <= 100 * 1020^2 < 2^27)
    localparam integer RW = 29;      // folded column sums

    // the taps, signed 8-bit, input i at [i*8 +: 8]
    // column and row t passes over (centre, fold 1, fold 2, fold 3, fold 4)
    localparam [39:0] TP = {8'sd3, 8'sd6, 8'sd7, 8'sd6, 8'sd5};
    localparam [39:0] TQ = {8'sd3, 8'sd4, 8'sd0, -8'sd3, -8'sd5};
    // u t passes over (difference 1 .. 4)
    localparam [31:0] UP = {8'sd12, 8'sd18, 8'sd14, 8'sd6};
    localparam [31:0] UQ = {8'sd12, 8'sd12, 8'sd0, -8'sd3};
    // the q term subtracted
    localparam [39:0] NTQ = {-8'sd3, -8'sd4, 8'sd0, 8'sd3, 8'sd5};
    localparam [31:0] NUQ = {-8'sd12, -8'sd12, 8'sd0, 8'sd3};

    // ------------------------------------------------ the inputs, registered
    // the enable drives every register of the unit (~10,000 loads): it leaves a flip-flop
    // that Vivado replicates (max_fanout), as harris_frame's ce_dp does for the core
    (* max_fanout = 400 *) reg ce_q = 1'b0;
    reg [7:0]      pix_q;
    reg [AW-1:0]   col_q;
    reg [TAGW-1:0] tag_q;
    initial out_valid = 1'b0;
    always @(posedge clk) begin
        ce_q      <= ce;
        pix_q     <= pix;
        col_q     <= col;
        tag_q     <= tag_in;
        out_valid <= ce_q;
    end

    // ------------------------------------------------ the column of 11 pixels
    wire [79:0] colw;
    reg  [79:0] colr;
    reg  [7:0]  p1, p2;
    reg  [AW-1:0] a1, a2;
    line_buffer #(.DEPTH(MAX_WIDTH), .WIDTH(80), .AW(AW)) lb (
        .clk(clk), .ce(ce_q), .raddr(col_q), .rdata(colw), .waddr(a2),
        .wdata({colr[71:0], p2})
    );
    always @(posedge clk) begin
        if (ce_q) begin
            p1   <= pix_q;
            a1   <= col_q;
            p2   <= p1;
            a2   <= a1;
            colr <= colw;
        end
    end
    wire unused_top = &{1'b0, colr[79:72]};
    // row j of the column, 0 oldest (top) .. 10 newest
    wire [7:0] row [0:10];
    genvar j, k;
    generate
        for (j = 0; j < 10; j = j + 1) begin : g_row
            assign row[j] = colr[(9-j)*8 +: 8];
        end
    endgenerate
    assign row[10] = p2;

    // ------------------------------------------------ the nine Sobels of the column
    // window row j (v = j - 4) is the Sobel centred on pixel row j + 1
    reg  [8:0]        e3 [0:8];   // top + bottom
    reg  signed [9:0] d3 [0:8];   // bottom - top
    reg  [7:0]        m3 [0:8];   // middle
    reg  [9:0]        sv [0:8];   // vertical [1 2 1]
    reg  signed [9:0] dv [0:8];   // vertical [-1 0 1]
    reg  [9:0]        sva [0:8], svb [0:8];  // one and two columns back
    reg  signed [9:0] dva [0:8], dvb [0:8];
    reg  signed [10:0] gx5 [0:8], gy5 [0:8], gx6 [0:8], gy6 [0:8];
    reg  signed [9:0]  dm5 [0:8];
    reg  signed [21:0] pxx [0:8], pxy [0:8], pyy [0:8];
    integer q;
    always @(posedge clk) begin
        if (ce_q) begin
            for (q = 0; q < 9; q = q + 1) begin
                e3[q]  <= {1'b0, row[q]} + {1'b0, row[q+2]};
                d3[q]  <= $signed({2'b00, row[q+2]}) - $signed({2'b00, row[q]});
                m3[q]  <= row[q+1];
                sv[q]  <= {1'b0, e3[q]} + {1'b0, m3[q], 1'b0};
                dv[q]  <= d3[q];
                sva[q] <= sv[q];
                svb[q] <= sva[q];
                dva[q] <= dv[q];
                dvb[q] <= dva[q];
                // columns x (newest), x - 1, x - 2: gx = right - left
                gx5[q] <= $signed({1'b0, sv[q]}) - $signed({1'b0, svb[q]});
                gy5[q] <= $signed({dv[q][9], dv[q]}) + $signed({dvb[q][9], dvb[q]});
                dm5[q] <= dva[q];
                gx6[q] <= gx5[q];
                gy6[q] <= gy5[q] + $signed({dm5[q], 1'b0});
                // the products (|.| <= 1020^2 < 2^20), one DSP48E1 each
                pxx[q] <= gx6[q] * gx6[q];
                pxy[q] <= gx6[q] * gy6[q];
                pyy[q] <= gy6[q] * gy6[q];
            end
        end
    end

    // ------------------------------------------------ vertical folds (v and -v)
    // fs: (centre, S1..S4) = P(0), P(k) + P(-k); fd: D1..D4 = P(k) - P(-k)
    reg [5*PW-1:0] fsxx, fsxy, fsyy;
    reg [4*PW-1:0] fdxy, fdyy;
    always @(posedge clk) begin
        if (ce_q) begin
            fsxx[0 +: PW] <= pxx[4];
            fsxy[0 +: PW] <= pxy[4];
            fsyy[0 +: PW] <= pyy[4];
            for (q = 1; q <= 4; q = q + 1) begin
                fsxx[q*PW +: PW] <= pxx[4+q] + pxx[4-q];
                fsxy[q*PW +: PW] <= pxy[4+q] + pxy[4-q];
                fsyy[q*PW +: PW] <= pyy[4+q] + pyy[4-q];
                fdxy[(q-1)*PW +: PW] <= pxy[4+q] - pxy[4-q];
                fdyy[(q-1)*PW +: PW] <= pyy[4+q] - pyy[4-q];
            end
        end
    end

    // ------------------------------------------------ the ten column passes
    // channel n: 0..4 the p term (t Pxx, t Pxy, t Pyy, v t Pxy, v t Pyy), 5..9 the q term
    wire [10*CW-1:0] cs;
    csd_sum #(.NI(5), .IW(PW), .OW(CW), .DEPTH(CDEPTH), .COEF(TP)) cp0 (.clk(clk), .ce(ce_q), .in(fsxx), .out(cs[0*CW +: CW]));
    csd_sum #(.NI(5), .IW(PW), .OW(CW), .DEPTH(CDEPTH), .COEF(TP)) cp1 (.clk(clk), .ce(ce_q), .in(fsxy), .out(cs[1*CW +: CW]));
    csd_sum #(.NI(5), .IW(PW), .OW(CW), .DEPTH(CDEPTH), .COEF(TP)) cp2 (.clk(clk), .ce(ce_q), .in(fsyy), .out(cs[2*CW +: CW]));
    csd_sum #(.NI(4), .IW(PW), .OW(CW), .DEPTH(CDEPTH), .COEF(UP)) cp3 (.clk(clk), .ce(ce_q), .in(fdxy), .out(cs[3*CW +: CW]));
    csd_sum #(.NI(4), .IW(PW), .OW(CW), .DEPTH(CDEPTH), .COEF(UP)) cp4 (.clk(clk), .ce(ce_q), .in(fdyy), .out(cs[4*CW +: CW]));
    csd_sum #(.NI(5), .IW(PW), .OW(CW), .DEPTH(CDEPTH), .COEF(TQ)) cq0 (.clk(clk), .ce(ce_q), .in(fsxx), .out(cs[5*CW +: CW]));
    csd_sum #(.NI(5), .IW(PW), .OW(CW), .DEPTH(CDEPTH), .COEF(TQ)) cq1 (.clk(clk), .ce(ce_q), .in(fsxy), .out(cs[6*CW +: CW]));
    csd_sum #(.NI(5), .IW(PW), .OW(CW), .DEPTH(CDEPTH), .COEF(TQ)) cq2 (.clk(clk), .ce(ce_q), .in(fsyy), .out(cs[7*CW +: CW]));
    csd_sum #(.NI(4), .IW(PW), .OW(CW), .DEPTH(CDEPTH), .COEF(UQ)) cq3 (.clk(clk), .ce(ce_q), .in(fdxy), .out(cs[8*CW +: CW]));
    csd_sum #(.NI(4), .IW(PW), .OW(CW), .DEPTH(CDEPTH), .COEF(UQ)) cq4 (.clk(clk), .ce(ce_q), .in(fdyy), .out(cs[9*CW +: CW]));

    // ------------------------------------------------ nine columns of each, folded (u and -u)
    // rs[n]: (centre, S1..S4) of channel n; rd[n]: D1..D4 (channels 0, 1, 5, 6: the u t passes)
    wire [5*RW-1:0] rs [0:9];
    wire [4*RW-1:0] rd [0:9];
    generate
        for (j = 0; j < 10; j = j + 1) begin : g_ch
            // h[0] one column back .. h[7] eight back; the window's column i = 8 - back
            reg  signed [CW-1:0] h [0:7];
            wire signed [CW-1:0] cv = cs[j*CW +: CW];
            wire signed [CW-1:0] at [0:8];
            assign at[8] = cv;
            for (k = 0; k < 8; k = k + 1) begin : g_at
                assign at[7-k] = h[k];
            end
            reg [5*RW-1:0] s;
            reg [4*RW-1:0] d;
            integer m;
            always @(posedge clk) begin
                if (ce_q) begin
                    h[0] <= cv;
                    for (m = 1; m < 8; m = m + 1) h[m] <= h[m-1];
                    s[0 +: RW] <= {{(RW-CW){at[4][CW-1]}}, at[4]};
                    for (m = 1; m <= 4; m = m + 1) begin
                        s[m*RW +: RW] <= $signed(at[4+m]) + $signed(at[4-m]);
                        d[(m-1)*RW +: RW] <= $signed(at[4+m]) - $signed(at[4-m]);
                    end
                end
            end
            assign rs[j] = s;
            assign rd[j] = d;
        end
    endgenerate
    // the differences of channels 2, 3, 4, 7, 8, 9 are not used (Yosys removes them)
    wire unused_rd = &{1'b0, rd[2], rd[3], rd[4], rd[7], rd[8], rd[9]};

    // ------------------------------------------------ the fourteen row passes, p less q
    wire [31:0] ao, co;
    wire signed [32:0] bo;
    wire signed [34:0] r1o, r2o;
    csd_sum #(.NI(10), .IW(RW), .OW(32), .DEPTH(RDEPTH), .COEF({NTQ, TP})) ra (
        .clk(clk), .ce(ce_q), .in({rs[5], rs[0]}), .out(ao));
    csd_sum #(.NI(10), .IW(RW), .OW(33), .DEPTH(RDEPTH), .COEF({NTQ, TP})) rb (
        .clk(clk), .ce(ce_q), .in({rs[6], rs[1]}), .out(bo));
    csd_sum #(.NI(10), .IW(RW), .OW(32), .DEPTH(RDEPTH), .COEF({NTQ, TP})) rc (
        .clk(clk), .ce(ce_q), .in({rs[7], rs[2]}), .out(co));
    // r1 = u p (Pxx) + p (v p Pxy) - u q (Pxx) - q (v q Pxy)
    csd_sum #(.NI(18), .IW(RW), .OW(35), .DEPTH(RDEPTH), .COEF({NTQ, NUQ, TP, UP})) rr1 (
        .clk(clk), .ce(ce_q), .in({rs[8], rd[5], rs[3], rd[0]}), .out(r1o));
    // r2 = u p (Pxy) + p (v p Pyy) - u q (Pxy) - q (v q Pyy)
    csd_sum #(.NI(18), .IW(RW), .OW(35), .DEPTH(RDEPTH), .COEF({NTQ, NUQ, TP, UP})) rr2 (
        .clk(clk), .ce(ce_q), .in({rs[9], rd[6], rs[4], rd[1]}), .out(r2o));
    assign a = ao;
    assign b = bo;
    assign c = co;
    assign r1 = r1o;
    assign r2 = r2o;

    // ------------------------------------------------ the tag
    pipe_delay #(.WIDTH(TAGW), .DEPTH(LAT), .RST_BITS(0)) tagd (
        .clk(clk), .rst(1'b0), .ce(ce_q), .din(tag_q), .dout(tag_out));
endmodule

`resetall
