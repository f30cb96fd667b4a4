`resetall
`timescale 1ns / 1ps
`default_nettype none

// tb_harris_nms: the core's NMS built factored (NMS_LOG = 0) against the logarithmic
// build (NMS_LOG = 1, the one the Verilator co-simulation proves bit-exact against
// harrier-sim), on pseudo-random scores from a small range (ties and plateaus are
// common), with random clock-enable gaps: the same corners and the same 3x3 windows.
module tb_harris_nms;
    reg clk = 1'b0;
    always #5 clk = ~clk;
    localparam integer W = 40, H = 30;
    reg  rst = 1'b1;
    reg  ce = 1'b0;
    reg  signed [31:0] score;
    reg  [15:0] x, y;
    integer errs = 0, corners = 0, t;
    reg [31:0] lfsr = 32'h1357_9BDF;
    wire [33:0] tag = {1'b1, 1'b0, y, x};

    wire c0, c1;
    wire [15:0] x0, y0, x1, y1;
    wire signed [31:0] s0, s1;
    wire [287:0] w0, w1;
    wire [33:0] t0, t1;
    harris_nms #(.MAX_WIDTH(64), .AW(6), .NMS_LOG(0)) lin (
        .clk(clk), .rst(rst), .ce(ce), .width(W[15:0]), .height(H[15:0]), .threshold(32'd2),
        .score(score), .tag_in(tag), .corner(c0), .cx(x0), .cy(y0), .cscore(s0),
        .win3(w0), .tag_out(t0));
    harris_nms #(.MAX_WIDTH(64), .AW(6), .NMS_LOG(1)) lg (
        .clk(clk), .rst(rst), .ce(ce), .width(W[15:0]), .height(H[15:0]), .threshold(32'd2),
        .score(score), .tag_in(tag), .corner(c1), .cx(x1), .cy(y1), .cscore(s1),
        .win3(w1), .tag_out(t1));

    initial begin
        score = 0;
        x = 0;
        y = 0;
        repeat (3) @(posedge clk);
        rst = 1'b0;
        for (t = 0; t < W * H * 4; t = t + 1) begin
            @(posedge clk);
            #1;
            if (c0 !== c1 || (c0 && (x0 !== x1 || y0 !== y1 || s0 !== s1 || w0 !== w1))) begin
                errs = errs + 1;
                if (errs < 5) $display("t=%0d: lin %b (%0d,%0d) log %b (%0d,%0d)", t, c0, x0, y0, c1, x1, y1);
            end
            if (ce && c0) corners = corners + 1;
            lfsr = {lfsr[30:0], lfsr[31] ^ lfsr[21] ^ lfsr[1] ^ lfsr[0]};
            ce = lfsr[9:8] != 2'b00;
            if (ce) begin
                score = $signed({28'd0, lfsr[3:0]}) - 32'sd4;
                if (x == W - 1) begin
                    x = 0;
                    y = (y == H + 1) ? 16'd0 : y + 16'd1;
                end else begin
                    x = x + 16'd1;
                end
            end
        end
        if (errs == 0 && corners > 0) $display("tb_harris_nms: PASS (%0d corners)", corners);
        else $display("tb_harris_nms: FAIL (%0d mismatches, %0d corners)", errs, corners);
        $finish;
    end
    wire unused = &{1'b0, t0, t1};
endmodule

`resetall
