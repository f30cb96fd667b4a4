`default_nettype none
// NMS_LOG 0 = 1 (issue 13): a miter of harris_nms's linear (NMS_LOG = 0) and logarithmic
// (NMS_LOG = 1) maximum, same inputs, any ce pattern, any scores and slot tags, WIDTH and
// HEIGHT free in their legal range (SPEC.md §1: 16 ..= MAX_WIDTH, 16 ..= MAX_HEIGHT; they
// may even change between slots, which only adds behaviours), THRESHOLD any u32 (scores
// in a small range, below): every
// output equal in every cycle. Both start from the same state: every register and memory
// word 0 (harris_nms_miter.sby: setundef -init -zero after memory_map), as the FPGA's
// configuration leaves them, then a reset.
module harris_nms_miter #(
    parameter integer MAX_WIDTH  = 32,
    parameter integer MAX_HEIGHT = 32,
    parameter integer CE_ONE     = 0,  // 1: ce held at 1 (the `prove` task, below)
    parameter integer SMALL      = 1   // 1: scores in -8 ..= 7 (below)
) (
    input wire               clk,
    input wire               rst,
    input wire               ce,
    input wire [15:0]        width,
    input wire [15:0]        height,
    input wire [31:0]        threshold,
    input wire signed [31:0] score,
    input wire [33:0]        tag_in
);
    localparam integer AW = $clog2(MAX_WIDTH);
    // With SMALL (the bmc and cover tasks), scores in -8 ..= 7 (and the line buffers' words, cut to one free value in
    // harris_nms_miter.sby, whose four lanes are scores too): the builds differ only in the
    // order of the compare-selects that form the maximum of the same five V values, and a
    // compare-select network's result depends only on the order (and ties) of its inputs,
    // every pattern of which 16 levels give for 5 values. Full 32-bit values make the
    // solver's work explode past ~14 steps with ce free. The prove task has full scores.
    wire [127:0] tap_rd1;  // lin.rd1 (= log.rd1), driven by `connect` in the .sby
    function small(input [31:0] v);
        small = $signed(v) >= -32'sd8 && $signed(v) <= 32'sd7;
    endfunction
    always @(*) if (SMALL != 0)
        assume (small(score) && small(tap_rd1[31:0]) && small(tap_rd1[63:32])
                && small(tap_rd1[95:64]) && small(tap_rd1[127:96]));
    reg past_valid = 1'b0;
    always @(posedge clk) past_valid <= 1'b1;
    // With CE_ONE (the `prove` task) ce = 1 and rst free: the ce_hold job proves that a
    // cycle with ce = 0 changes no register of harris_nms (either build), so the outputs of
    // any ce pattern are those of ce = 1 with each slot's values held through the stalls.
    // Then every register is a function of the last few slots' inputs (the line buffers
    // are cut), whatever the start: k-induction proves the outputs equal.
    generate if (CE_ONE != 0) begin : g_ce1
        always @(*) assume (ce);
    end else begin : g_reset
        always @(*) assume (rst == !past_valid);
    end endgenerate
    always @(*) assume (width >= 16 && width <= MAX_WIDTH && height >= 16 && height <= MAX_HEIGHT);

    wire              c0, c1;
    wire [15:0]       cx0, cx1, cy0, cy1;
    wire signed [31:0] s0, s1;
    wire [9*32-1:0]   w0, w1;
    wire [33:0]       t0, t1;
    harris_nms #(.MAX_WIDTH(MAX_WIDTH), .AW(AW), .TAG_W(34), .NMS_LOG(0)) lin (
        .clk(clk), .rst(rst), .ce(ce), .width(width), .height(height), .threshold(threshold),
        .score(score), .tag_in(tag_in), .corner(c0), .cx(cx0), .cy(cy0), .cscore(s0),
        .win3(w0), .tag_out(t0)
    );
    harris_nms #(.MAX_WIDTH(MAX_WIDTH), .AW(AW), .TAG_W(34), .NMS_LOG(1)) log (
        .clk(clk), .rst(rst), .ce(ce), .width(width), .height(height), .threshold(threshold),
        .score(score), .tag_in(tag_in), .corner(c1), .cx(cx1), .cy(cy1), .cscore(s1),
        .win3(w1), .tag_out(t1)
    );

    always @(*) begin
        assert (c0 == c1);
        assert (cx0 == cx1 && cy0 == cy1 && s0 == s1);
        assert (w0 == w1);
        assert (t0 == t1);
    end

    // not vacuous: corners come out (one, two, and one that needed the 5-column maximum,
    // i.e. a V over the window's other columns that was close: above the centre row's
    // neighbours); and a stall between
    always @(posedge clk) if (past_valid && !rst) begin
        cover (c0);
        cover (c0 && $past(c0, 3));
        cover (c0 && !$past(ce) && $past(ce, 2));
    end
endmodule
