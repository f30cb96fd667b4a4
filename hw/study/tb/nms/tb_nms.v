`resetall
`timescale 1ns / 1ps
`default_nettype none

// tb_nms: nms_factored (LOG = 0 and 1) against nms_naive, the O(N^2) reference, for
// N = 3, 5, 7, 11, 15, 21, on pseudo-random scores from a small range (so that plateaus
// and ties are common), with the clock enable low about a quarter of the time (and the
// inputs garbage while it is). Each design's decision is filed under the slot it belongs
// to (its LAT: the output after the e-th enabled edge is slot e - LAT's), and every slot
// after the first N + 2 rows is compared.
module tb_nms;
    reg clk = 1'b0;
    always #5 clk = ~clk;
    localparam integer W  = 29;          // row width (columns)
    localparam integer NS = W * 200;     // slots
    localparam integer WARM = W * 23;    // the largest window's rows, and two more
    reg  signed [31:0] score;
    reg  [4:0]  col;
    reg  ce;
    integer errs = 0, checks = 0, wins = 0, t, e, c, sl;
    reg [31:0] lfsr = 32'hACE1_2345;
    reg [31:0] lfce = 32'h1357_9BDF;

    `define TRIO(NAME, NN) \
        wire nv_``NAME, fl_``NAME, fg_``NAME; \
        reg  hn_``NAME [0:NS-1]; \
        reg  hl_``NAME [0:NS-1]; \
        reg  hg_``NAME [0:NS-1]; \
        nms_naive #(.N(NN), .MAX_WIDTH(32), .AW(5)) nai_``NAME ( \
            .clk(clk), .ce(ce), .score(score), .col(col), .is_max(nv_``NAME)); \
        nms_factored #(.N(NN), .LOG(0), .MAX_WIDTH(32), .AW(5)) lin_``NAME ( \
            .clk(clk), .ce(ce), .score(score), .col(col), .is_max(fl_``NAME)); \
        nms_factored #(.N(NN), .LOG(1), .MAX_WIDTH(32), .AW(5)) log_``NAME ( \
            .clk(clk), .ce(ce), .score(score), .col(col), .is_max(fg_``NAME)); \
        always @(posedge clk) if (ce) begin \
            #1; \
            if (e - nai_``NAME.LAT >= 0 && e - nai_``NAME.LAT < NS) hn_``NAME[e - nai_``NAME.LAT] = nv_``NAME; \
            if (e - lin_``NAME.LAT >= 0 && e - lin_``NAME.LAT < NS) hl_``NAME[e - lin_``NAME.LAT] = fl_``NAME; \
            if (e - log_``NAME.LAT >= 0 && e - log_``NAME.LAT < NS) hg_``NAME[e - log_``NAME.LAT] = fg_``NAME; \
        end

    `define CHECK(NAME, NN) \
        for (sl = WARM; sl < NS - 40; sl = sl + 1) begin \
            checks = checks + 1; \
            wins = wins + hn_``NAME[sl]; \
            if (hl_``NAME[sl] !== hn_``NAME[sl] || hg_``NAME[sl] !== hn_``NAME[sl]) begin \
                errs = errs + 1; \
                if (errs < 6) $display("N=%0d slot %0d: naive %b factored %b logarithmic %b", \
                    NN, sl, hn_``NAME[sl], hl_``NAME[sl], hg_``NAME[sl]); \
            end \
        end

    `TRIO(n3, 3)
    `TRIO(n5, 5)
    `TRIO(n7, 7)
    `TRIO(n11, 11)
    `TRIO(n15, 15)
    `TRIO(n21, 21)

    initial begin
        score = 0;
        col = 0;
        ce = 1'b1;
        e = 0;  // enabled edges so far
        c = 0;  // slots presented
        for (t = 0; c < NS + 40; t = t + 1) begin
            @(posedge clk);
            if (ce) e = e + 1;
            #2;
            lfce = {lfce[30:0], lfce[31] ^ lfce[21] ^ lfce[1] ^ lfce[0]};
            ce = lfce[1:0] != 2'b00;
            if (ce) begin
                // the next slot (the previous one was taken by the edge, if enabled)
                lfsr = {lfsr[30:0], lfsr[31] ^ lfsr[21] ^ lfsr[1] ^ lfsr[0]};
                score = $signed({28'd0, lfsr[3:0]}) - 32'sd6;  // -6 ..= 9
                col = (c % W);
                c = c + 1;
            end else begin
                score = $signed(lfce) >>> 4;  // garbage while disabled
                col = lfce[9:5];
            end
        end
        `CHECK(n3, 3)
        `CHECK(n5, 5)
        `CHECK(n7, 7)
        `CHECK(n11, 11)
        `CHECK(n15, 15)
        `CHECK(n21, 21)
        if (errs == 0 && wins > 0)
            $display("tb_nms: PASS (%0d slots x 2 forms over 6 sizes, %0d maxima, %0d cycles for %0d enabled)",
                     checks, wins, t, e);
        else $display("tb_nms: FAIL (%0d of %0d, %0d maxima)", errs, checks, wins);
        $finish;
    end
endmodule

`resetall
