`resetall
`timescale 1ns / 1ps
`default_nettype none

// nms_naive: the O(N^2) reference for nms_factored: an N x N register window of scores
// and N^2 - 1 comparisons with the centre, with the spec's raster tie rule (strictly
// greater than the neighbours before it in raster order, at least as great as those
// after it). It exists to be synthesised beside nms_factored (hw/AREA.md) and as the
// oracle of its test bench. Pipelined as harris_nms is: the line buffer's data leaves the
// RAMB output register, every comparison is registered (one compare between registers)
// and the N^2 - 1 results are ANDed by a registered tree of 6-input ANDs (and_tree).
// Latency LAT = 3 + ceil(log6(N^2 - 1)) enabled cycles (N = 3, 5: 5; 7 .. 13: 6; 15 .. 31:
// 7): is_max belongs to the window whose newest slot was presented LAT enabled cycles
// earlier. Rows must be at least 3 columns wide.
module nms_naive #(
    parameter integer N         = 5,     // window side, odd, 3 ..= 31
    parameter integer SW        = 32,    // score bits (signed)
    parameter integer MAX_WIDTH = 2048,  // line-buffer depth
    parameter integer AW        = 11     // $clog2(MAX_WIDTH)
) (
    input  wire                 clk,
    input  wire                 ce,
    input  wire signed [SW-1:0] score,
    input  wire [AW-1:0]        col,
    output wire                 is_max
);
    localparam integer R = (N - 1) / 2;
    localparam integer NC = N * N - 1;   // comparisons
    function integer levels(input integer v);  // and_tree's latency at FANIN 6
        integer t;
        begin
            levels = 0;
            for (t = v; t > 1; t = (t + 5) / 6) levels = levels + 1;
        end
    endfunction
    /* verilator lint_off UNUSEDPARAM */  // read by the test bench (hw/study/tb/nms)
    localparam integer LAT = 3 + levels(NC);
    /* verilator lint_on UNUSEDPARAM */
    initial begin
        if (N < 3 || N > 31 || N % 2 != 1) begin
            $error("nms_naive: N must be odd in 3..31 (instance %m)");
            $finish;
        end
    end

    // stage 1: the input; stage 2: the column of rows yn-1 .. yn-N+1 (fields 0 .. N-2)
    wire [(N-1)*SW-1:0] colw;
    reg  [SW-1:0]       s1, s2;
    reg  [AW-1:0]       a1, a2;
    line_buffer #(.DEPTH(MAX_WIDTH), .WIDTH((N-1)*SW), .AW(AW), .READ_LATENCY(2)) lb (
        .clk(clk), .ce(ce), .raddr(col), .rdata(colw), .waddr(a2),
        .wdata({colw[(N-2)*SW-1:0], s2})
    );
    always @(posedge clk) begin
        if (ce) begin
            s1 <= score;
            a1 <= col;
            s2 <= s1;
            a2 <= a1;
        end
    end
    wire unused_top = &{1'b0, colw[(N-1)*SW-1:(N-2)*SW]};

    // window (j, k), stage 2: row j (0 oldest), column k (N-1 newest); stage 3: its
    // comparison with the centre (R, R), strict before it in raster order; result index
    // the raster position j*N + k, the centre left out
    wire [NC-1:0] ok;
    wire signed [SW-1:0] c;   // the centre (R, R)
    genvar j, k;
    generate
        for (j = 0; j < N; j = j + 1) begin : g_row
            wire [SW-1:0] cur;
            if (j == N - 1) begin : g_new
                assign cur = s2;
            end else begin : g_old
                assign cur = colw[(N-2-j)*SW +: SW];
            end
            reg  [SW-1:0] sr [0:N-2];   // sr[q]: cur q + 1 slots back
            integer q;
            always @(posedge clk) begin
                if (ce) begin
                    sr[0] <= cur;
                    for (q = 1; q < N - 1; q = q + 1) sr[q] <= sr[q-1];
                end
            end
            if (j == R) begin : g_centre
                assign c = sr[R-1];   // column R: N-1-R = R slots back
            end
            for (k = 0; k < N; k = k + 1) begin : g_col
                localparam integer P = j * N + k;
                if (P != R * N + R) begin : g_c
                    wire signed [SW-1:0] v = (k == N - 1) ? cur : sr[N-2-k];
                    reg r;
                    always @(posedge clk) begin
                        if (ce) r <= (P < R * N + R) ? (v < c) : (v <= c);
                    end
                    assign ok[(P < R * N + R) ? P : P - 1] = r;
                end
            end
        end
    endgenerate
    // stages 4 ..: their AND
    and_tree #(.COUNT(NC), .FANIN(6)) tree (.clk(clk), .ce(ce), .in(ok), .out(is_max));
endmodule

`resetall
