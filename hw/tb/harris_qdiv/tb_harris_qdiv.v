`resetall
`timescale 1ns / 1ps
`default_nettype none

// tb_harris_qdiv: harris_qdiv (as harris_fit instantiates it) against SPEC.md §5's formula
// in 64-bit arithmetic, sign(num) * min(128, floor((512|num| + den) / (2 den))), on a new
// operand every enabled slot with random stalls: random operands at every quotient scale,
// exact rounding ties (512|num| + den a multiple of 2 den) and their neighbours, the
// saturation edge, den <= 0, the zero flag, and the widths' extremes.
module tb_harris_qdiv;
    localparam integer NW = 38, DW = 41, LAT = 10;
    localparam integer N = 20000;
    reg clk = 1'b0;
    always #5 clk = ~clk;
    reg                 ce = 1'b1;
    reg  [NW-1:0]       nmag;
    reg                 neg, zero;
    reg  signed [DW-1:0] den;
    wire signed [15:0]  off;
    harris_qdiv #(.NW(NW), .DW(DW)) dut (
        .clk(clk), .ce(ce), .nmag(nmag), .neg(neg), .den(den), .zero(zero), .off(off)
    );

    function integer ref_off(input [NW-1:0] m, input sg, input signed [DW-1:0] d, input z);
        reg [63:0] q;
        begin
            if (z || d <= 0) ref_off = 0;
            else begin
                q = ({26'd0, m} * 64'd512 + {{(64-DW){1'b0}}, d}) / ({{(64-DW){1'b0}}, d} * 64'd2);
                if (q > 64'd128) q = 64'd128;
                ref_off = sg ? -q[31:0] : q[31:0];
            end
        end
    endfunction

    function [63:0] rnd64(input integer dummy_unused);
        rnd64 = {$random, $random};
    endfunction

    // one operand set: kind picks the shape
    reg [63:0] r, k, m;
    task pick(input integer kind);
        begin
            r = rnd64(0);
            zero = (kind == 5) ? 1'b1 : (($random & 31) == 0);
            neg = $random;
            case (kind)
                0: begin  // random den, |num| at a random quotient scale
                    den = {1'b0, r[DW-2:0] >> ($random & 31)};
                    if (den == 0) den = 1;
                    m = ({26'd0, den[DW-2:0]} * ({$random} % 300)) >> 9;
                    m = m + ({$random} % 5) - 2;
                    nmag = m[NW-1:0];
                end
                1, 2: begin  // a tie: den = 512 k, 512|num| + den = (2j) den -> |num| = (2j - 1) k
                    k = ({$random} % 2147483) + 1;
                    if (kind == 2) k = k << ({$random} % 8);
                    den = k * 512;
                    m = (2 * ({$random} % 140) + 1) * k + ({$random} % 3) - 1;  // and +-1
                    nmag = m[NW-1:0];
                end
                3: begin  // extremes
                    den = (($random & 1) != 0) ? {1'b0, {(DW-1){1'b1}}} : 1;
                    nmag = (($random & 1) != 0) ? {NW{1'b1}} : r[NW-1:0] >> ({$random} % 38);
                end
                4: begin  // den <= 0
                    den = -$signed({1'b0, r[DW-2:0] >> ({$random} % 40)});
                    nmag = r[NW-1:0];
                end
                default: begin
                    den = {1'b0, r[DW-2:0]};
                    nmag = r[NW-1:0];
                end
            endcase
        end
    endtask

    integer pend [0:LAT-1];
    integer errs, n, i, p, seen;
    integer kinds [0:5];
    initial begin
        errs = 0;
        n = 0;
        seen = 0;
        for (p = 0; p < LAT; p = p + 1) pend[p] = 32'h7fffffff;  // none
        for (i = 0; i < N + LAT; i = i + 1) begin
            ce = ($random & 3) != 0;
            pick({$random} % 6);
            @(posedge clk);
            if (ce) begin
                for (p = LAT - 1; p > 0; p = p - 1) pend[p] = pend[p-1];
                pend[0] = (i < N) ? ref_off(nmag, neg, den, zero) : 32'h7fffffff;
            end
            #1;
            if (pend[LAT-1] != 32'h7fffffff) begin
                if (ce) n = n + 1;
                if (off !== pend[LAT-1][15:0]) begin
                    errs = errs + 1;
                    if (errs < 5) $display("slot %0d: got %0d, want %0d", i, off, pend[LAT-1]);
                end
            end
        end
        if (errs == 0) $display("tb_harris_qdiv: PASS (%0d quotients)", n);
        else $display("tb_harris_qdiv: FAIL (%0d of %0d)", errs, n);
        $finish;
    end
endmodule

`resetall
