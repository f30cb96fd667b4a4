`default_nettype none
// harris_nms: corners are at least 3 slots apart (no corner in the two slots after a
// corner), the assumption that harris_fit's shared divider and the core's liveness job
// (harris_core_live.sby) rest on. Any scores, tags, WIDTH, HEIGHT, THRESHOLD and resets.
// ce is held at 1: the ce_hold job proves that a cycle with ce = 0 changes no register of
// harris_nms, so its slots with any ce pattern are those of ce = 1 with stalls between, and
// "3 slots apart" counts slots. Proved by k-induction: the decision of a slot depends only
// on the last ~10 slots' registers (the line buffer's contents are any value). Checked
// from the 12th slot after power-up (below).
module harris_nms_props #(
    parameter integer MAX_WIDTH = 16
) (
    input wire               clk,
    input wire               rst,
    input wire [15:0]        width,
    input wire [15:0]        height,
    input wire [31:0]        threshold,
    input wire signed [31:0] score,
    input wire [33:0]        tag_in
);
    localparam integer AW = $clog2(MAX_WIDTH);
    wire              corner;
    wire [15:0]       cx, cy;
    wire signed [31:0] cscore;
    wire [9*32-1:0]   win3;
    wire [33:0]       tag_out;
    harris_nms #(.MAX_WIDTH(MAX_WIDTH), .AW(AW), .TAG_W(34)) dut (
        .clk(clk), .rst(rst), .ce(1'b1), .width(width), .height(height), .threshold(threshold),
        .score(score), .tag_in(tag_in), .corner(corner), .cx(cx), .cy(cy), .cscore(cscore),
        .win3(win3), .tag_out(tag_out)
    );

    reg [1:0] seen = 2'd0;  // the two slots before this one (their corner outputs)
    // slots since power-up, up to 12: the registers' power-up values have left the
    // decision's inputs by then (in the core, no slot that early is in the region anyway:
    // a corner is at least 6 rows in)
    reg [3:0] warm = 4'd0;
    always @(posedge clk) begin
        seen <= {seen[0], corner};
        if (warm != 4'd12) warm <= warm + 4'd1;
    end
    always @(*) if (warm == 4'd12) spaced: assert (!(corner && seen != 2'd0));

    always @(posedge clk) begin
        cover (corner && warm == 4'd12);
        cover (corner && $past(corner, 3));
    end
endmodule
