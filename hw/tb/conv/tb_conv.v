`resetall
`timescale 1ns / 1ps
`default_nettype none

// tb_conv: conv_factored against conv_naive (the O(N^2) reference) on a pseudo-random
// frame, N = 3, 5, 7, 11, rank 1 (binomial) and rank 2 (a kernel that is not separable).
// Both see the same slot stream; the naive output is 2 slots earlier.
module tb_conv;
    reg clk = 1'b0;
    always #5 clk = ~clk;
    localparam integer W = 24;
    reg  [7:0]  pix;
    reg  [4:0]  col;
    integer errs = 0, checks = 0, t;
    reg [31:0] lfsr = 32'h1234_5678;

    // rank 2: u0 = [1 2 1 ..], v0 = binomial; u1 = [1 -1 ..], v1 = [3 0 -2 ..]
    localparam [2*5*16-1:0] U5 = {16'd1, 16'hffff, 16'd1, 16'hffff, 16'd1,  16'd1, 16'd4, 16'd6, 16'd4, 16'd1};
    localparam [2*5*16-1:0] V5 = {16'd5, 16'd0, 16'hfffe, 16'd0, 16'd3,  16'd1, 16'd2, 16'd3, 16'd2, 16'd1};

    `define PAIR(NAME, NN, RK, UU, VV) \
        wire signed [47:0] f_``NAME, n_``NAME; \
        reg  signed [47:0] n1_``NAME, n2_``NAME; \
        conv_factored #(.N(NN), .RANK(RK), .U(UU), .V(VV), .MAX_WIDTH(32), .AW(5)) fac_``NAME ( \
            .clk(clk), .ce(1'b1), .pix(pix), .col(col), .out(f_``NAME)); \
        conv_naive #(.N(NN), .RANK(RK), .U(UU), .V(VV), .MAX_WIDTH(32), .AW(5)) nai_``NAME ( \
            .clk(clk), .ce(1'b1), .pix(pix), .col(col), .out(n_``NAME)); \
        always @(posedge clk) begin n1_``NAME <= n_``NAME; n2_``NAME <= n1_``NAME; end

    `PAIR(b3, 3, 1, 0, 0)
    `PAIR(b5, 5, 1, 0, 0)
    `PAIR(b7, 7, 1, 0, 0)
    `PAIR(b11, 11, 1, 0, 0)
    `PAIR(r5, 5, 2, U5, V5)

    initial begin
        pix = 0;
        col = 0;
        for (t = 0; t < W * 40; t = t + 1) begin
            @(posedge clk);
            #1;
            if (t == W * 20) $display("sample: %0d %0d %0d %0d %0d", f_b3, f_b5, f_b7, f_b11, f_r5);
            if (t > W * 14) begin
                checks = checks + 1;
                if (f_b3 !== n2_b3 || f_b5 !== n2_b5 || f_b7 !== n2_b7 || f_b11 !== n2_b11 || f_r5 !== n2_r5) begin
                    errs = errs + 1;
                    if (errs < 5) $display("t=%0d: %0d/%0d %0d/%0d %0d/%0d %0d/%0d %0d/%0d", t,
                        f_b3, n2_b3, f_b5, n2_b5, f_b7, n2_b7, f_b11, n2_b11, f_r5, n2_r5);
                end
            end
            lfsr = {lfsr[30:0], lfsr[31] ^ lfsr[21] ^ lfsr[1] ^ lfsr[0]};
            pix = lfsr[7:0];
            col = (col == W - 1) ? 5'd0 : col + 5'd1;
        end
        if (errs == 0) $display("tb_conv: PASS (%0d slots x 5 kernels)", checks);
        else $display("tb_conv: FAIL (%0d of %0d)", errs, checks);
        $finish;
    end
endmodule

`resetall
