`resetall
`timescale 1ns / 1ps
`default_nettype none

// tb_nms: nms_factored (LOG = 0 and 1) against nms_naive, the O(N^2) reference, for
// N = 3, 5, 7, 11, on pseudo-random scores from a small range (so that plateaus and
// ties are common). nms_factored is one slot later than nms_naive.
module tb_nms;
    reg clk = 1'b0;
    always #5 clk = ~clk;
    localparam integer W = 29;
    reg  signed [31:0] score;
    reg  [4:0]  col;
    integer errs = 0, checks = 0, wins = 0, t;
    reg [31:0] lfsr = 32'hACE1_2345;

    `define TRIO(NAME, NN) \
        wire nv_``NAME, fl_``NAME, fg_``NAME; \
        reg  nd_``NAME; \
        nms_naive #(.N(NN), .MAX_WIDTH(32), .AW(5)) nai_``NAME ( \
            .clk(clk), .ce(1'b1), .score(score), .col(col), .is_max(nv_``NAME)); \
        nms_factored #(.N(NN), .LOG(0), .MAX_WIDTH(32), .AW(5)) lin_``NAME ( \
            .clk(clk), .ce(1'b1), .score(score), .col(col), .is_max(fl_``NAME)); \
        nms_factored #(.N(NN), .LOG(1), .MAX_WIDTH(32), .AW(5)) log_``NAME ( \
            .clk(clk), .ce(1'b1), .score(score), .col(col), .is_max(fg_``NAME)); \
        always @(posedge clk) nd_``NAME <= nv_``NAME;

    `TRIO(n3, 3)
    `TRIO(n5, 5)
    `TRIO(n7, 7)
    `TRIO(n11, 11)

    initial begin
        score = 0;
        col = 0;
        for (t = 0; t < W * 200; t = t + 1) begin
            @(posedge clk);
            #1;
            if (t > W * 14) begin
                checks = checks + 1;
                wins = wins + nd_n5 + nd_n11;
                if (fl_n3 !== nd_n3 || fg_n3 !== nd_n3 || fl_n5 !== nd_n5 || fg_n5 !== nd_n5
                    || fl_n7 !== nd_n7 || fg_n7 !== nd_n7 || fl_n11 !== nd_n11 || fg_n11 !== nd_n11) begin
                    errs = errs + 1;
                    if (errs < 5) $display("t=%0d: naive %b%b%b%b lin %b%b%b%b log %b%b%b%b", t,
                        nd_n3, nd_n5, nd_n7, nd_n11, fl_n3, fl_n5, fl_n7, fl_n11, fg_n3, fg_n5, fg_n7, fg_n11);
                end
            end
            lfsr = {lfsr[30:0], lfsr[31] ^ lfsr[21] ^ lfsr[1] ^ lfsr[0]};
            score = $signed({28'd0, lfsr[3:0]}) - 32'sd6;  // -6 ..= 9
            col = (col == W - 1) ? 5'd0 : col + 5'd1;
        end
        if (errs == 0 && wins > 0) $display("tb_nms: PASS (%0d slots x 4 sizes x 2 forms, %0d maxima)", checks, wins);
        else $display("tb_nms: FAIL (%0d of %0d, %0d maxima)", errs, checks, wins);
        $finish;
    end
endmodule

`resetall
