`resetall
`timescale 1ns / 1ps
`default_nettype none

// nms_factored: N x N non-max suppression with the raster tie rule, as the paper's
// factored and logarithmic forms, for the area comparison with nms_naive. With M(r) the
// maximum of row r over the N window columns, the centre s wins iff
//     max(M(y-R..y-1)) < s, max(left R) < s, max(right R) <= s, max(M(y+1..y+R)) <= s.
// The row maxima are computed once, on the incoming row, and kept in the line buffer.
//   LOG = 0 (factored, O(N)): the row maximum by a chain of N-1 comparators, the R rows
//     above and below by chains of R-1 over N-1 buffered row maxima.
//   LOG = 1 (logarithmic, O(log N)): sliding maxima by doubling, m_b = max(m_{b-1},
//     m_{b-1} delayed 2^(b-1)); the results are kept in FIFOs of length n/2^i (shift
//     registers along the row, line-buffer fields down the columns), so only the leading
//     edge of the comparison tree is computed: floor(log2 N) + popcount(N) - 1
//     comparators for the row maximum, floor(log2 R) + popcount(R) - 1 for the R rows,
//     whose maximum is delayed R+1 rows to serve as the rows above.
// Latency 3: is_max belongs to the window whose newest slot came three cycles earlier.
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
    initial begin
        if (N < 3 || N > 31 || N % 2 != 1 || (LOG != 0 && LOG != 1)) begin
            $error("nms_factored: N must be odd in 3..31, LOG 0 or 1 (instance %m)");
            $finish;
        end
    end

    function signed [SW-1:0] smax(input signed [SW-1:0] a, input signed [SW-1:0] b);
        smax = (a > b) ? a : b;
    endfunction
    function integer flog2(input integer v);
        integer t;
        begin
            flog2 = 0;
            for (t = v; t > 1; t = t / 2) flog2 = flog2 + 1;
        end
    endfunction
    // delay of level b of a doubling tree over L elements: what the next level and
    // the composition of L from its bits need
    function integer offset_of(input integer l, input integer b);  // sum of higher set bits
        offset_of = (l >> (b + 1)) << (b + 1);
    endfunction
    function integer delay_of(input integer l, input integer b);
        integer a;
        begin
            a = (b < flog2(l)) ? (1 << b) : 0;
            if (((l >> b) & 1) != 0 && offset_of(l, b) > a) a = offset_of(l, b);
            delay_of = a;
        end
    endfunction
    function integer base_of(input integer l, input integer b);  // fields before level b
        integer c;
        begin
            base_of = 0;
            for (c = 0; c < b; c = c + 1) base_of = base_of + delay_of(l, c);
        end
    endfunction

    genvar b;

    // ------------------------------------------------ row maximum over N slots
    wire signed [SW-1:0] hmax;
    generate
        if (LOG == 0) begin : g_hlin
            reg signed [SW-1:0] sh [0:N-2];
            integer q;
            always @(posedge clk) begin
                if (ce) begin
                    sh[0] <= score;
                    for (q = 1; q < N - 1; q = q + 1) sh[q] <= sh[q-1];
                end
            end
            reg signed [SW-1:0] hm;
            always @(*) begin
                hm = score;
                for (q = 0; q < N - 1; q = q + 1) hm = smax(hm, sh[q]);
            end
            assign hmax = hm;
        end else begin : g_hlog
            localparam integer LH = flog2(N);
            for (b = 0; b <= LH; b = b + 1) begin : g_lv
                wire signed [SW-1:0] m;           // max of the 2^b newest slots
                localparam integer D = delay_of(N, b);
                if (b == 0) begin : g_in
                    assign m = score;
                end else begin : g_up
                    assign m = smax(g_lv[b-1].m, g_lv[b-1].fifo[(1 << (b-1)) - 1]);
                end
                reg signed [SW-1:0] fifo [0:(D > 0 ? D : 1) - 1];  // m delayed 1..D
                integer q;
                always @(posedge clk) begin
                    if (ce && D > 0) begin
                        fifo[0] <= m;
                        for (q = 1; q < D; q = q + 1) fifo[q] <= fifo[q-1];
                    end
                end
            end
            // compose N from its bits, high to low
            for (b = LH; b >= 0; b = b - 1) begin : g_cmp
                wire signed [SW-1:0] term;
                wire signed [SW-1:0] acc;
                if (offset_of(N, b) == 0) begin : g_now
                    assign term = g_lv[b].m;
                end else begin : g_del
                    assign term = g_lv[b].fifo[offset_of(N, b) - 1];
                end
                if (b == LH) begin : g_first
                    assign acc = term;
                end else if (((N >> b) & 1) != 0) begin : g_take
                    assign acc = smax(g_cmp[b+1].acc, term);
                end else begin : g_skip
                    assign acc = g_cmp[b+1].acc;
                    wire unused_term = &{1'b0, term};
                end
            end
            assign hmax = g_cmp[0].acc;
        end
    endgenerate

    // ------------------------------------------------ stage 0: read the column
    localparam integer LR = flog2(R);
    localparam integer VF = (LOG == 0) ? (N - 1) : (base_of(R, LR + 1) + R + 1);  // vertical fields
    localparam integer BB = base_of(R, LR + 1);     // LOG = 1: first field of the delayed B
    localparam integer FW = (VF + R) * SW;          // + R rows of scores
    wire [FW-1:0] colw;
    wire [FW-1:0] wword;
    reg  [VF*SW-1:0] vword;   // the vertical fields written back
    wire [R*SW-1:0]  sword;   // the score rows written back
    reg  signed [SW-1:0] h1, s1;
    reg  [AW-1:0] a1;
    line_buffer #(.DEPTH(MAX_WIDTH), .WIDTH(FW), .AW(AW)) lb (
        .clk(clk), .ce(ce), .raddr(col), .rdata(colw), .waddr(a1), .wdata(wword)
    );
    always @(posedge clk) begin
        if (ce) begin
            h1 <= hmax;
            s1 <= score;
            a1 <= col;
        end
    end
    // field f of the word: [f*SW +: SW]; scores S(yn-1..yn-R) are fields VF .. VF+R-1
    function signed [SW-1:0] fld(input [FW-1:0] w, input integer f);
        fld = w[f*SW +: SW];
    endfunction

    // ------------------------------------------------ stage 1: the rows
    reg signed [SW-1:0] above, below;
    generate
        if (LOG == 0) begin : g_vlin
            // fields 0..N-2: M(yn-1) .. M(yn-N+1)
            reg signed [SW-1:0] bl, ab;
            integer q;
            always @(*) begin
                bl = h1;                       // M(yn-R+1 .. yn)
                for (q = 0; q < R - 1; q = q + 1) bl = smax(bl, fld(colw, q));
                ab = fld(colw, N - 2);         // M(yn-N+1 .. yn-R-1)
                for (q = 1; q < R; q = q + 1) ab = smax(ab, fld(colw, N - 2 - q));
                vword = {colw[0 +: (N-2)*SW], h1};
            end
            always @(posedge clk) begin
                if (ce) begin
                    below <= bl;
                    above <= ab;
                end
            end
        end else begin : g_vlog
            wire [(LR+1)*SW-1:0] vflat;
            for (b = 0; b <= LR; b = b + 1) begin : g_lv
                wire signed [SW-1:0] v;   // max of the 2^b newest rows
                if (b == 0) begin : g_in
                    assign v = h1;
                end else begin : g_up
                    assign v = smax(g_lv[b-1].v, fld(colw, base_of(R, b - 1) + (1 << (b-1)) - 1));
                end
                assign vflat[b*SW +: SW] = v;
            end
            for (b = LR; b >= 0; b = b - 1) begin : g_cmp
                wire signed [SW-1:0] term;
                wire signed [SW-1:0] acc;
                if (offset_of(R, b) == 0) begin : g_now
                    assign term = g_lv[b].v;
                end else begin : g_del
                    assign term = fld(colw, base_of(R, b) + offset_of(R, b) - 1);
                end
                if (b == LR) begin : g_first
                    assign acc = term;
                end else if (((R >> b) & 1) != 0) begin : g_take
                    assign acc = smax(g_cmp[b+1].acc, term);
                end else begin : g_skip
                    assign acc = g_cmp[b+1].acc;
                    wire unused_term = &{1'b0, term};
                end
            end
            wire signed [SW-1:0] bnow = g_cmp[0].acc;   // max M(yn-R+1 .. yn)
            integer lv, q;
            always @(*) begin
                vword = colw[0 +: VF*SW];
                // each level's FIFO of rows: new value in front
                for (lv = 0; lv <= LR; lv = lv + 1)
                    for (q = delay_of(R, lv) - 1; q >= 0; q = q - 1)
                        vword[(base_of(R, lv) + q)*SW +: SW] =
                            (q == 0) ? vflat[lv*SW +: SW] : colw[(base_of(R, lv) + q - 1)*SW +: SW];
                vword[BB*SW +: SW] = bnow;
                vword[(BB+1)*SW +: R*SW] = colw[BB*SW +: R*SW];
            end
            always @(posedge clk) begin
                if (ce) begin
                    below <= bnow;
                    above <= fld(colw, BB + R);   // B delayed R+1 rows: max M(y-R .. y-1)
                end
            end
        end
    endgenerate

    generate
        if (R > 1) begin : g_s
            assign sword = {colw[VF*SW +: (R-1)*SW], s1};
        end else begin : g_s1
            assign sword = s1;
        end
    endgenerate
    assign wword = {sword, vword};

    // centre row y = yn - R, column k slots back at index k
    reg signed [SW-1:0] cen [0:N-1];
    integer i;
    always @(posedge clk) begin
        if (ce) begin
            cen[0] <= fld(colw, VF + R - 1);
            for (i = 1; i < N; i = i + 1) cen[i] <= cen[i-1];
        end
    end

    // ------------------------------------------------ stage 2: the decision
    reg signed [SW-1:0] lm, rm;
    always @(*) begin
        rm = cen[0];
        for (i = 1; i < R; i = i + 1) rm = smax(rm, cen[i]);
        lm = cen[R+1];
        for (i = R + 2; i < N; i = i + 1) lm = smax(lm, cen[i]);
    end
    wire signed [SW-1:0] s = cen[R];
    always @(posedge clk) begin
        if (ce) is_max <= (above < s) && (lm < s) && (rm <= s) && (below <= s);
    end
endmodule

`resetall
