`resetall
`timescale 1ns / 1ps
`default_nettype none

// tb_conv: conv_factored and conv_naive (SYM = 0 and the mirror-folded SYM = 1),
// constant and programmable taps, against a direct convolution computed here from the
// pixel history: N = 3, 5, 7, 11, 21 (tent kernels), rank 2 and 3 kernels that are not
// separable (one of them not symmetric either), full-range random taps loaded through the
// coefficient ports (mirror-symmetric ones for SYM = 1), ce low on a fifth of the cycles
// (every register must hold). Exact comparison on every cycle once the window is inside
// the history.
module tb_conv;
    reg clk = 1'b0;
    always #5 clk = ~clk;
    localparam integer W = 24, SLOTS = W * 30, TW = 12;
    localparam integer KMAX = 21 * 21;
    reg  [7:0]  pix = 8'd0;
    reg  [4:0]  col = 5'd0;
    reg         ce = 1'b0;
    reg         we = 1'b0;
    reg  [9:0]  addr = 10'd0;
    reg  [31:0] data = 32'd0;
    reg  [7:0]  hist [0:SLOTS-1];
    integer e = 0, errs = 0, checks = 0, t, i, j, k;
    reg [31:0] lfsr = 32'h1234_5678;

    function integer clog2(input integer v);
        integer q;
        begin
            clog2 = 0;
            for (q = v - 1; q > 0; q = q / 2) clog2 = clog2 + 1;
        end
    endfunction

    // K[j][k] = sum_r U_r[j] V_r[k], 32-bit entries at (j*n + k)*32
    function [KMAX*32-1:0] kern(input integer n, input integer rk,
                                input [4*21*TW-1:0] u, input [4*21*TW-1:0] v);
        integer r, a, b, s;
        reg signed [TW-1:0] x, y;
        begin
            kern = 0;
            for (a = 0; a < n; a = a + 1)
                for (b = 0; b < n; b = b + 1) begin
                    s = 0;
                    for (r = 0; r < rk; r = r + 1) begin
                        x = u[(r*n + a)*TW +: TW];
                        y = v[(r*n + b)*TW +: TW];
                        s = s + x * y;
                    end
                    kern[(a*n + b)*32 +: 32] = s;
                end
        end
    endfunction
    // the window whose newest pixel is slot s: pixel (j, k) is slot s - (N-1-j)*W - (N-1-k)
    function signed [63:0] direct(input integer s, input integer n, input [KMAX*32-1:0] kf);
        integer a, b;
        reg signed [63:0] acc;
        begin
            acc = 0;
            for (a = 0; a < n; a = a + 1)
                for (b = 0; b < n; b = b + 1)
                    acc = acc + $signed(kf[(a*n + b)*32 +: 32]) * $signed({56'd0, hist[s - (n-1-a)*W - (n-1-b)]});
            direct = acc;
        end
    endfunction
    function [4*21*TW-1:0] tent(input integer n, input integer rk);
        integer r, a;
        begin
            tent = 0;
            for (r = 0; r < rk; r = r + 1)
                for (a = 0; a < n; a = a + 1)
                    tent[(r*n + a)*TW +: TW] = ((a < n / 2) ? a + 1 : n - a) * (((1 << (TW - 1)) - 1) / (n / 2 + 1));
        end
    endfunction

    // one pair (factored, naive with SYM = SY) with the same taps; LAT from the modules'
    // comments
    `define PAIR(NAME, NN, RK, PR, SY, UU, VV) \
        localparam [RK*NN*TW-1:0] U_``NAME = UU, V_``NAME = VV; \
        wire signed [47:0] f_``NAME, n_``NAME; \
        conv_factored #(.N(NN), .RANK(RK), .TW(TW), .PROG(PR), .U(U_``NAME), .V(V_``NAME), .MAX_WIDTH(32), .AW(5)) \
            fac_``NAME (.clk(clk), .ce(ce), .pix(pix), .col(col), .coef_we(we && sel == 2*id_``NAME), \
                .coef_addr(addr), .coef_data(data[TW-1:0]), .out(f_``NAME)); \
        conv_naive #(.N(NN), .RANK(RK), .TW(TW), .KW(2*TW+2), .PROG(PR), .SYM(SY), .U(U_``NAME), .V(V_``NAME), .MAX_WIDTH(32), .AW(5)) \
            nai_``NAME (.clk(clk), .ce(ce), .pix(pix), .col(col), .coef_we(we && sel == 2*id_``NAME + 1), \
                .coef_addr(addr), .coef_data(data[2*TW+1:0]), .out(n_``NAME));

    integer sel = -1;
    localparam integer id_b3 = 0, id_b5 = 1, id_b7 = 2, id_b11 = 3, id_b21 = 4, id_r5 = 5, id_p7 = 6, id_p5 = 7,
                       id_f7 = 8, id_q7 = 9, id_q5 = 10;
    // rank 2, 5 x 5: u0 = [1 4 6 4 1], v0 = [1 2 3 2 1]; u1 = [1 -1 1 -1 1], v1 = [3 0 -2 0 5]
    localparam [2*5*TW-1:0] U5 = {12'd1, 12'hfff, 12'd1, 12'hfff, 12'd1,  12'd1, 12'd4, 12'd6, 12'd4, 12'd1};
    localparam [2*5*TW-1:0] V5 = {12'd5, 12'd0, 12'hffe, 12'd0, 12'd3,  12'd1, 12'd2, 12'd3, 12'd2, 12'd1};

    `PAIR(b3, 3, 1, 0, 1, 0, 0)
    `PAIR(b5, 5, 1, 0, 1, 0, 0)
    `PAIR(b7, 7, 1, 0, 1, 0, 0)
    `PAIR(b11, 11, 1, 0, 1, 0, 0)
    `PAIR(b21, 21, 1, 0, 1, 0, 0)
    `PAIR(f7, 7, 1, 0, 0, 0, 0)    // the tent, unfolded
    `PAIR(r5, 5, 2, 0, 0, U5, V5)  // not mirror-symmetric (v1)
    `PAIR(p7, 7, 3, 1, 0, 0, 0)
    `PAIR(p5, 5, 1, 1, 0, 0, 0)
    `PAIR(q7, 7, 2, 1, 1, 0, 0)    // random mirror-symmetric rank 2, folded
    `PAIR(q5, 5, 1, 1, 1, 0, 0)

    reg [KMAX*32-1:0] k_b3, k_b5, k_b7, k_b11, k_b21, k_f7, k_r5, k_p7, k_p5, k_q7, k_q5;

    task check(input integer n, input integer rk, input integer sym, input [KMAX*32-1:0] kf,
               input signed [47:0] fo, input signed [47:0] no);
        integer lf, ln, sf, sn;
        reg signed [63:0] want;
        begin
            lf = 5 + 2 * clog2(n) + clog2(rk);
            ln = sym ? 6 + clog2((n + 1) / 2 * ((n + 1) / 2)) : 4 + clog2(n * n);
            sf = e - lf;
            sn = e - ln;
            if (sf >= (n-1)*W + n - 1 && sf < SLOTS) begin
                checks = checks + 1;
                want = direct(sf, n, kf);
                if (fo !== want[47:0]) begin
                    errs = errs + 1;
                    if (errs < 8) $display("e=%0d factored N=%0d rank %0d: %0d, want %0d", e, n, rk, fo, want);
                end
            end
            if (sn >= (n-1)*W + n - 1 && sn < SLOTS) begin
                checks = checks + 1;
                want = direct(sn, n, kf);
                if (no !== want[47:0]) begin
                    errs = errs + 1;
                    if (errs < 8) $display("e=%0d naive N=%0d rank %0d SYM %0d: %0d, want %0d", e, n, rk, sym, no, want);
                end
            end
        end
    endtask

    // load random full-range taps into a programmable pair; sym: u_r, v_r mirror-symmetric
    // (tap j = tap n-1-j), the naive one loaded with the H x H quadrant of K only
    task load(input integer id, input integer n, input integer rk, input integer sym,
              output [KMAX*32-1:0] kf);
        reg [4*21*TW-1:0] u, v;
        integer hh;
        begin
            u = 0;
            v = 0;
            for (i = 0; i < rk * n; i = i + 1) begin
                lfsr = {lfsr[30:0], lfsr[31] ^ lfsr[21] ^ lfsr[1] ^ lfsr[0]};
                u[i*TW +: TW] = (i % n == 0) ? 12'h800 : lfsr[11:0];   // -2048: the widest product
                lfsr = {lfsr[30:0], lfsr[31] ^ lfsr[21] ^ lfsr[1] ^ lfsr[0]};
                v[i*TW +: TW] = (i % n == 0) ? 12'h800 : lfsr[23:12];
                if (sym && i % n > (n - 1) / 2) begin
                    u[i*TW +: TW] = u[(i - i % n + n - 1 - i % n)*TW +: TW];
                    v[i*TW +: TW] = v[(i - i % n + n - 1 - i % n)*TW +: TW];
                end
            end
            kf = kern(n, rk, u, v);
            @(negedge clk);
            we = 1'b1;
            sel = 2 * id;
            for (i = 0; i < rk * n; i = i + 1) begin
                addr = i; data = u[i*TW +: TW]; @(negedge clk);
                addr = rk * n + i; data = v[i*TW +: TW]; @(negedge clk);
            end
            sel = 2 * id + 1;
            hh = (n + 1) / 2;
            if (sym)
                for (i = 0; i < hh * hh; i = i + 1) begin
                    addr = i; data = kf[((i / hh)*n + i % hh)*32 +: 32]; @(negedge clk);
                end
            else
                for (i = 0; i < n * n; i = i + 1) begin
                    addr = i; data = kf[i*32 +: 32]; @(negedge clk);
                end
            we = 1'b0;
            sel = -1;
        end
    endtask

    initial begin
        for (t = 0; t < SLOTS; t = t + 1) begin
            lfsr = {lfsr[30:0], lfsr[31] ^ lfsr[21] ^ lfsr[1] ^ lfsr[0]};
            hist[t] = (t % 97 < 3) ? 8'hff : lfsr[7:0];  // some runs of 255, the widest sums
        end
        k_b3 = kern(3, 1, tent(3, 1), tent(3, 1));
        k_b5 = kern(5, 1, tent(5, 1), tent(5, 1));
        k_b7 = kern(7, 1, tent(7, 1), tent(7, 1));
        k_b11 = kern(11, 1, tent(11, 1), tent(11, 1));
        k_b21 = kern(21, 1, tent(21, 1), tent(21, 1));
        k_f7 = k_b7;
        k_r5 = kern(5, 2, U5, V5);
        load(id_p7, 7, 3, 0, k_p7);
        load(id_p5, 5, 1, 0, k_p5);
        load(id_q7, 7, 2, 1, k_q7);
        load(id_q5, 5, 1, 1, k_q5);
        @(negedge clk);
        pix = hist[0];
        col = 0;
        ce = 1'b1;
        while (e < SLOTS + 40) begin
            @(posedge clk);
            if (ce) e = e + 1;
            #1;
            // every cycle; a held output is checked again
            check(3, 1, 1, k_b3, f_b3, n_b3);
            check(5, 1, 1, k_b5, f_b5, n_b5);
            check(7, 1, 1, k_b7, f_b7, n_b7);
            check(11, 1, 1, k_b11, f_b11, n_b11);
            check(21, 1, 1, k_b21, f_b21, n_b21);
            check(7, 1, 0, k_f7, f_f7, n_f7);
            check(5, 2, 0, k_r5, f_r5, n_r5);
            check(7, 3, 0, k_p7, f_p7, n_p7);
            check(5, 1, 0, k_p5, f_p5, n_p5);
            check(7, 2, 1, k_q7, f_q7, n_q7);
            check(5, 1, 1, k_q5, f_q5, n_q5);
            lfsr = {lfsr[30:0], lfsr[31] ^ lfsr[21] ^ lfsr[1] ^ lfsr[0]};
            ce = (lfsr[2:0] != 3'd0 && lfsr[4:3] != 2'd0) ? 1'b1 : 1'b0;  // ~ 1 in 5 low
            pix = (e < SLOTS) ? hist[e] : 8'd0;
            col = e % W;
        end
        if (errs == 0 && checks > 10000) $display("tb_conv: PASS (%0d checks, 11 kernels x factored/naive)", checks);
        else $display("tb_conv: FAIL (%0d of %0d)", errs, checks);
        $finish;
    end
endmodule

`resetall
