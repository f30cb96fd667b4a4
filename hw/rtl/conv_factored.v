`resetall
`timescale 1ns / 1ps
`default_nettype none

// conv_factored: an N x N convolution of 8-bit pixels as the paper's factored form, for
// the area comparison with conv_naive (hw/README.md). A separable kernel K = u (x) v
// becomes a window accumulator (N-1 line buffers of pixels) feeding a vertical 1-D pass
// (N taps) and a horizontal 1-D pass (N taps over a shift register): O(N) multipliers
// instead of O(N^2). A kernel that is not separable is taken in its low-rank form,
// K = sum_r u_r (x) v_r (an SVD truncated to RANK terms): RANK such pairs of passes over
// the one shared set of line buffers. The output is the sum over the window whose
// newest pixel is the current slot (centre (N-1)/2 columns left and rows up).
module conv_factored #(
    parameter integer N         = 5,     // kernel side, odd, 3 ..= 15
    parameter integer RANK      = 1,     // separable terms, 1 ..= 4
    parameter integer TW        = 16,    // tap bits (signed)
    // taps, term r tap j at [(r*N + j)*TW +: TW]; 0 selects the binomial row C(N-1, j)
    parameter [RANK*N*TW-1:0] U = 0,     // vertical taps
    parameter [RANK*N*TW-1:0] V = 0,     // horizontal taps
    parameter integer MAX_WIDTH = 2048,  // line-buffer depth, pixels
    parameter integer AW        = 11,    // $clog2(MAX_WIDTH)
    parameter integer OW        = 48     // output bits (signed)
) (
    input  wire                 clk,
    input  wire                 ce,
    input  wire [7:0]           pix,
    input  wire [AW-1:0]        col,     // column of the slot, 0 ..= WIDTH-1
    output reg  signed [OW-1:0] out
);
    initial begin
        if (N < 3 || N > 15 || N % 2 != 1 || RANK < 1 || RANK > 4) begin
            $error("conv_factored: N must be odd in 3..15, RANK in 1..4 (instance %m)");
            $finish;
        end
    end

    function [RANK*N*TW-1:0] binomial(input integer n);
        integer r, j, c;
        begin
            binomial = {RANK*N*TW{1'b0}};
            for (r = 0; r < RANK; r = r + 1) begin
                c = 1;
                for (j = 0; j < n; j = j + 1) begin
                    binomial[(r*n + j)*TW +: TW] = c[TW-1:0];
                    c = c * (n - 1 - j) / (j + 1);
                end
            end
        end
    endfunction
    localparam [RANK*N*TW-1:0] UT = (U == 0) ? binomial(N) : U;
    localparam [RANK*N*TW-1:0] VT = (V == 0) ? binomial(N) : V;

    // window accumulator: the column of N pixels for every slot
    wire [(N-1)*8-1:0] colw;
    reg  [7:0]         p1;
    reg  [AW-1:0]      a1;
    wire [(N-1)*8-1:0] wword;
    generate
        if (N > 2) begin : g_shift
            assign wword = {colw[(N-2)*8-1:0], p1};
        end
    endgenerate
    line_buffer #(.DEPTH(MAX_WIDTH), .WIDTH((N-1)*8), .AW(AW)) lb (
        .clk(clk), .ce(ce), .raddr(col), .rdata(colw), .waddr(a1), .wdata(wword)
    );
    always @(posedge clk) begin
        if (ce) begin
            p1 <= pix;
            a1 <= col;
        end
    end
    wire unused_top = &{1'b0, colw[(N-1)*8-1:(N-2)*8]};

    // row j of the column, j = 0 oldest .. N-1 newest
    wire signed [OW-1:0] row [0:N-1];
    genvar j, r;
    generate
        for (j = 0; j < N - 1; j = j + 1) begin : g_row
            assign row[j] = $signed({{(OW-8){1'b0}}, colw[(N-2-j)*8 +: 8]});
        end
    endgenerate
    assign row[N-1] = $signed({{(OW-8){1'b0}}, p1});

    wire [RANK*OW-1:0] terms;
    generate
        for (r = 0; r < RANK; r = r + 1) begin : g_rank
            // vertical 1-D pass
            reg signed [OW-1:0] vacc;
            integer q;
            always @(*) begin
                vacc = {OW{1'b0}};
                for (q = 0; q < N; q = q + 1)
                    vacc = vacc + row[q] * $signed(UT[(r*N + q)*TW +: TW]);
            end
            reg signed [OW-1:0] vs;
            reg signed [OW-1:0] hs [0:N-2];
            always @(posedge clk) begin
                if (ce) begin
                    vs <= vacc;
                    hs[0] <= vs;
                    for (q = 1; q < N - 1; q = q + 1) hs[q] <= hs[q-1];
                end
            end
            // horizontal 1-D pass: element k is N-1-k slots back
            reg signed [OW-1:0] hacc;
            integer p;
            always @(*) begin
                hacc = vs * $signed(VT[(r*N + N - 1)*TW +: TW]);
                for (p = 0; p < N - 1; p = p + 1)
                    hacc = hacc + hs[N-2-p] * $signed(VT[(r*N + p)*TW +: TW]);
            end
            reg signed [OW-1:0] hsum;
            always @(posedge clk) begin
                if (ce) hsum <= hacc;
            end
            assign terms[r*OW +: OW] = hsum;
        end
    endgenerate

    reg signed [OW-1:0] total;
    integer t;
    always @(*) begin
        total = {OW{1'b0}};
        for (t = 0; t < RANK; t = t + 1) total = total + $signed(terms[t*OW +: OW]);
    end
    always @(posedge clk) begin
        if (ce) out <= total;
    end
endmodule

`resetall
