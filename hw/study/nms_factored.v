`resetall
`timescale 1ns / 1ps
`default_nettype none

// nms_factored: N x N non-max suppression with the raster tie rule, as the paper's
// factored and logarithmic forms, for the area comparison with nms_naive, pipelined as
// harris_nms is: one compare-select between registers, the comparison results registered
// and ANDed in the next stage, payload delays without reset (SRLs). With M(r) the maximum
// of row r over the N window columns, the centre s wins iff
//     max(M(y-R..y-1)) < s, max(left R) < s, max(right R) <= s, max(M(y+1..y+R)) <= s.
// The row maxima are computed once, on the incoming row (nms_slide, L = N), and kept in
// block RAM; the centre row's R scores left and right of s come from R rows of scores.
//   LOG = 0 (factored, O(N)): N-1 compare-selects for the row maximum (a registered
//     tree over N taps), registered trees of R-1 over the buffered row maxima of the R
//     rows below and above, and of R-1 over the centre row's R right and R left scores.
//   LOG = 1 (logarithmic, O(log N)): the row maximum by doubling (nms_slide); the R rows
//     below by doubling down the columns, level b's row FIFO a line buffer of its own
//     written in the stage where the level is computed, R composed from its bits; the
//     rows above are that maximum R+1 rows later (a FIFO of R+1 rows); the right R by
//     doubling along the centre row and the left R the same, R+1 slots later.
// Every line buffer is read two stages before the stage that writes it back (its data
// leaves the RAMB output register), so rows must be at least 3 columns wide.
// Latency LAT enabled cycles (is_max belongs to the window whose newest slot was
// presented LAT enabled cycles earlier), with lat(L) = clog2(L) (LOG = 0) or
// floor(log2 L) + popcount(L) - 1 (LOG = 1):
//     LOG = 0: 3 + lat(N) + lat(R)       (N = 3, 5, 7, 11, 15, 21, 31: 5, 7, 8, 10, 10, 12, 12)
//     LOG = 1: 3 + lat(N) + 2 lat(R)     (N = 3, 5, 7, 11, 15, 21, 31: 5, 8, 11, 14, 17, 17, 23)
// (the stage that writes the row maxima, the rows below, the centre row's maxima, then
// the comparisons and their AND).
module nms_factored #(
    parameter integer N         = 5,     // window side, odd, 3 ..= 31
    parameter integer LOG       = 1,     // 0: factored, 1: logarithmic
    parameter integer SW        = 32,    // score bits (signed)
    parameter integer MAX_WIDTH = 2048,
    parameter integer AW        = 11
) (
    input  wire                 clk,
    input  wire                 ce,
    input  wire signed [SW-1:0] score,
    input  wire [AW-1:0]        col,
    output reg                  is_max
);
    localparam integer R = (N - 1) / 2;

    function integer flog2(input integer v);
        integer t;
        begin
            flog2 = 0;
            for (t = v; t > 1; t = t / 2) flog2 = flog2 + 1;
        end
    endfunction
    function integer clog2(input integer v);
        integer t;
        begin
            clog2 = 0;
            for (t = v - 1; t > 0; t = t / 2) clog2 = clog2 + 1;
        end
    endfunction
    function integer popcount(input integer v);
        integer t;
        begin
            popcount = 0;
            for (t = v; t > 0; t = t / 2) popcount = popcount + (t % 2);
        end
    endfunction
    function integer slide_lat(input integer l);  // nms_slide's LAT
        slide_lat = (l == 1) ? 0 : (LOG == 0) ? clog2(l) : flog2(l) + popcount(l) - 1;
    endfunction
    // LOG = 1, the vertical doubling over R rows (as nms_slide, in rows): level b's FIFO
    // keeps the level of the D(b) rows above, for the next level (2^b back) and for the
    // composition of R (offset(b) back: the higher set bits of R)
    localparam integer LR = flog2(R);
    function integer offset_of(input integer b);
        offset_of = (R >> (b + 1)) << (b + 1);
    endfunction
    function integer rows_of(input integer b);
        integer a;
        begin
            a = (b < LR) ? (1 << b) : 0;
            if (((R >> b) & 1) != 0 && offset_of(b) > a) a = offset_of(b);
            rows_of = a;
        end
    endfunction
    function integer steps_above(input integer b);  // composition steps before bit b's
        integer c;
        begin
            steps_above = 0;
            for (c = LR - 1; c > b; c = c - 1) steps_above = steps_above + ((R >> c) & 1);
        end
    endfunction

    localparam integer S_H  = 1 + slide_lat(N);                          // row maximum
    localparam integer S_B  = (LOG == 0) ? S_H : S_H + LR + popcount(R) - 1;  // rows below
    localparam integer S_V  = S_B + ((LOG == 0) ? clog2(R) : slide_lat(R));  // all 4 maxima
    /* verilator lint_off UNUSEDPARAM */  // read by the test bench (hw/study/tb/nms)
    localparam integer LAT  = S_V + 2;
    /* verilator lint_on UNUSEDPARAM */
    localparam integer AMAX = S_B;    // the last stage that addresses a line buffer

    initial begin
        if (N < 3 || N > 31 || N % 2 != 1 || (LOG != 0 && LOG != 1)) begin
            $error("nms_factored: N must be odd in 3..31, LOG 0 or 1 (instance %m)");
            $finish;
        end
    end

    genvar b;
    integer qa, qx, qc;

    // ------------------------------------------------ stage 1: the input; the columns
    reg signed [SW-1:0] x1;
    reg [AW-1:0] adr [1:AMAX];  // adr[k]: col of the slot in stage k
    always @(posedge clk) begin
        if (ce) begin
            x1     <= score;
            adr[1] <= col;
            for (qa = 2; qa <= AMAX; qa = qa + 1) adr[qa] <= adr[qa-1];
        end
    end
    wire [(AMAX+1)*AW-1:0] adrf;  // adrf[k*AW +: AW]: the col of stage k, 0 the port
    assign adrf[0 +: AW] = col;
    generate
        for (b = 1; b <= AMAX; b = b + 1) begin : g_adr
            assign adrf[b*AW +: AW] = adr[b];
        end
    endgenerate
    wire unused_adr = &{1'b0, adrf};  // only the stages that address a line buffer are read

    // ------------------------------------------------ the row maximum, stage S_H
    wire signed [SW-1:0] hmax;
    nms_slide #(.L(N), .LOG(LOG), .W(SW)) hrow (.clk(clk), .ce(ce), .in(x1), .out(hmax));
    // the score itself, to the stage that writes the score rows
    localparam integer S_S = (LOG == 0) ? S_H : S_B;
    reg signed [SW-1:0] xd [2:S_S];
    always @(posedge clk) begin
        if (ce) begin
            xd[2] <= x1;
            for (qx = 3; qx <= S_S; qx = qx + 1) xd[qx] <= xd[qx-1];
        end
    end

    // ------------------------------------------------ the rows: above, below, centre
    wire signed [SW-1:0] above, below;   // stage S_V
    wire signed [SW-1:0] c0;             // centre row, newest column, stage S_S
    generate
        if (LOG == 0) begin : g_vlin
            // one line buffer: fields 0 .. N-2 M(yn-1 .. yn-N+1), N-1 .. N-2+R the scores
            // S(yn-1 .. yn-R); read at stage S_H-2, written back at S_H
            localparam integer F = N - 1 + R;
            wire [F*SW-1:0] rd;
            wire [R*SW-1:0] srow;
            if (R > 1) begin : g_s
                assign srow = {rd[(N-1)*SW +: (R-1)*SW], xd[S_H]};
            end else begin : g_s1
                assign srow = xd[S_H];
            end
            line_buffer #(.DEPTH(MAX_WIDTH), .WIDTH(F*SW), .AW(AW), .READ_LATENCY(2)) lb (
                .clk(clk), .ce(ce), .raddr(adrf[(S_H-2)*AW +: AW]), .rdata(rd), .waddr(adr[S_H]),
                .wdata({srow, rd[0 +: (N-2)*SW], hmax})
            );
            assign c0 = rd[(F-1)*SW +: SW];
            wire [R*SW-1:0] bin;   // M(yn .. yn-R+1)
            if (R > 1) begin : g_b
                assign bin = {rd[0 +: (R > 1 ? R - 1 : 1)*SW], hmax};
            end else begin : g_b1
                assign bin = hmax;
            end
            max_tree #(.COUNT(R), .W(SW)) tb (.clk(clk), .ce(ce), .in(bin), .out(below));
            max_tree #(.COUNT(R), .W(SW)) ta (.clk(clk), .ce(ce), .in(rd[R*SW +: R*SW]), .out(above));
        end else begin : g_vlog
            // level b (the max of the 2^b rows yn-2^b+1 .. yn) in stage S_H + b
            for (b = 0; b <= LR; b = b + 1) begin : g_lv
                localparam integer D = rows_of(b);
                wire signed [SW-1:0] v;
                if (b == 0) begin : g_in
                    assign v = hmax;
                end else begin : g_up
                    reg signed [SW-1:0] r;
                    wire signed [SW-1:0] p = g_lv[b-1].v;
                    wire signed [SW-1:0] o = g_lv[b-1].g_f.rd[((1 << (b-1)) - 1)*SW +: SW];
                    always @(posedge clk) begin
                        if (ce) r <= (p > o) ? p : o;
                    end
                    assign v = r;
                end
                if (D > 0) begin : g_f
                    // rows yn-1 .. yn-D of this level, read at S_H+b-2, written at S_H+b
                    wire [D*SW-1:0] rd;
                    wire [D*SW-1:0] wd;
                    if (D > 1) begin : g_sh
                        assign wd = {rd[0 +: (D > 1 ? D - 1 : 1)*SW], v};
                    end else begin : g_sh1
                        assign wd = v;
                    end
                    line_buffer #(.DEPTH(MAX_WIDTH), .WIDTH(D*SW), .AW(AW), .READ_LATENCY(2)) lb (
                        .clk(clk), .ce(ce), .raddr(adrf[(S_H+b-2)*AW +: AW]), .rdata(rd),
                        .waddr(adr[S_H + b]), .wdata(wd)
                    );
                    wire unused_top = &{1'b0, rd[(D-1)*SW +: SW]};
                end
            end
            // R from its bits, high to low: acc at stage S_H + LR + steps
            for (b = LR; b >= 0; b = b - 1) begin : g_cmp
                wire signed [SW-1:0] acc;
                if (b == LR) begin : g_first
                    assign acc = g_lv[LR].v;
                end else if (((R >> b) & 1) != 0) begin : g_take
                    // level b's rows offset(b) back, from stage S_H + b to the running max's
                    localparam integer DL = LR + steps_above(b) - b;
                    reg signed [SW-1:0] t [1:DL];
                    reg signed [SW-1:0] r;
                    integer k;
                    always @(posedge clk) begin
                        if (ce) begin
                            t[1] <= g_lv[b].g_f.rd[(offset_of(b) - 1)*SW +: SW];
                            for (k = 2; k <= DL; k = k + 1) t[k] <= t[k-1];
                        end
                    end
                    wire signed [SW-1:0] p = g_cmp[b+1].acc;
                    always @(posedge clk) begin
                        if (ce) r <= (p > t[DL]) ? p : t[DL];
                    end
                    assign acc = r;
                end else begin : g_skip
                    assign acc = g_cmp[b+1].acc;
                end
            end
            // stage S_B: B = max M(yn-R+1 .. yn); a FIFO of R+1 rows of B (fields 0 .. R)
            // and the R score rows (fields R+1 .. 2R), read at S_B-2, written at S_B
            localparam integer F = 2 * R + 1;
            wire signed [SW-1:0] bnow = g_cmp[0].acc;
            wire [F*SW-1:0] rd;
            wire [R*SW-1:0] srow;
            if (R > 1) begin : g_s
                assign srow = {rd[(R+1)*SW +: (R-1)*SW], xd[S_B]};
            end else begin : g_s1
                assign srow = xd[S_B];
            end
            line_buffer #(.DEPTH(MAX_WIDTH), .WIDTH(F*SW), .AW(AW), .READ_LATENCY(2)) lb (
                .clk(clk), .ce(ce), .raddr(adrf[(S_B-2)*AW +: AW]), .rdata(rd), .waddr(adr[S_B]),
                .wdata({srow, rd[0 +: R*SW], bnow})
            );
            assign c0 = rd[(F-1)*SW +: SW];
            // to stage S_V, beside the centre row's maxima
            localparam integer DV = slide_lat(R);
            if (DV > 0) begin : g_dv
                reg signed [SW-1:0] ad [1:DV];
                reg signed [SW-1:0] bd [1:DV];
                integer k;
                always @(posedge clk) begin
                    if (ce) begin
                        ad[1] <= rd[R*SW +: SW];   // B R+1 rows back: max M(y-R .. y-1)
                        bd[1] <= bnow;
                        for (k = 2; k <= DV; k = k + 1) begin
                            ad[k] <= ad[k-1];
                            bd[k] <= bd[k-1];
                        end
                    end
                end
                assign above = ad[DV];
                assign below = bd[DV];
            end else begin : g_dv0
                assign above = rd[R*SW +: SW];
                assign below = bnow;
            end
        end
    endgenerate

    // ------------------------------------------------ the centre row, stage S_V
    // c0 k slots back is the centre row's score k columns left of the newest column: the
    // centre is R back, its right neighbours 0 .. R-1 back, its left ones R+1 .. N-1 back
    wire signed [SW-1:0] rmax, lmax, s;
    localparam integer DC  = S_V - S_S;   // the centre-row maxima's latency
    localparam integer CSH = (LOG == 0) ? N - 1 : R + DC;
    reg signed [SW-1:0] csh [1:CSH];      // csh[k]: c0 k slots back
    always @(posedge clk) begin
        if (ce) begin
            csh[1] <= c0;
            for (qc = 2; qc <= CSH; qc = qc + 1) csh[qc] <= csh[qc-1];
        end
    end
    assign s = csh[R + DC];
    generate
        if (LOG == 0) begin : g_clin
            wire [R*SW-1:0] rin;
            wire [R*SW-1:0] lin;
            assign rin[0 +: SW] = c0;
            for (b = 1; b < R; b = b + 1) begin : g_r
                assign rin[b*SW +: SW] = csh[b];
            end
            for (b = 0; b < R; b = b + 1) begin : g_l
                assign lin[b*SW +: SW] = csh[R + 1 + b];
            end
            max_tree #(.COUNT(R), .W(SW)) tr (.clk(clk), .ce(ce), .in(rin), .out(rmax));
            max_tree #(.COUNT(R), .W(SW)) tl (.clk(clk), .ce(ce), .in(lin), .out(lmax));
        end else begin : g_clog
            nms_slide #(.L(R), .LOG(1), .W(SW)) cr (.clk(clk), .ce(ce), .in(c0), .out(rmax));
            // the left R: the right R's maximum R+1 slots later
            reg signed [SW-1:0] rd [1:R+1];
            integer k;
            always @(posedge clk) begin
                if (ce) begin
                    rd[1] <= rmax;
                    for (k = 2; k <= R + 1; k = k + 1) rd[k] <= rd[k-1];
                end
            end
            assign lmax = rd[R+1];
        end
    endgenerate

    // ------------------------------------------------ the decision: compare, then AND
    reg gt_a, gt_l, ge_r, ge_b;
    always @(posedge clk) begin
        if (ce) begin
            gt_a <= above < s;
            gt_l <= lmax < s;
            ge_r <= rmax <= s;
            ge_b <= below <= s;
            is_max <= gt_a && gt_l && ge_r && ge_b;
        end
    end
endmodule

`resetall
