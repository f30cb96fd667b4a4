`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_qdiv: the quantiser of the sub-pixel fit (SPEC.md §5), fully pipelined:
//     off = 0                                                   if zero or den <= 0
//     off = sign(num) * min(128, floor((512|num| + den) / (2 den)))   (1/256 px), den > 0
// computed as sign(num) * min(128, (q + 1) >> 1) with q = floor(512|num| / den): with
// 512|num| = a·den + r, both are (a + 1) >> 1, so the dividend needs no add and its low
// nine bits are zeros that shift in. A non-restoring divider: one add or subtract a
// quotient bit (the sign of the partial remainder picks the next one and is the bit), 9
// bits (256 and up saturates), then one adder for the rounding and the sign: 10 stages,
// each one carry chain. A stage subtracts X = den or -den from 2r as
// 2r - X = 2(r - (X + 1) >> 1) + X[0], with (X + 1) >> 1 for both carried beside it: a
// plain subtraction of a selected operand, 1 LUT a bit in Yosys (2r + (den ^ -pos) + pos
// costs it 2: the carry input and the computed operand each take a LUT).
module harris_qdiv #(
    parameter integer NW = 38,  // bits of nmag (unsigned)
    parameter integer DW = 41   // bits of den (signed); a positive den is < 2^(DW-1)
) (
    input  wire                 clk,
    input  wire                 ce,
    input  wire [NW-1:0]        nmag,  // |num|
    input  wire                 neg,   // num < 0
    input  wire signed [DW-1:0] den,
    input  wire                 zero,  // no maximum: the offset is 0 (so too if den <= 0)
    output reg  signed [15:0]   off    // -128 ..= 128
);
    localparam integer RW = DW + 1;  // the partial remainder, in [-2 den, 2 den)
    localparam integer QB = 9;       // quotient bits 8..0 (bit 8: saturated)
    initial begin
        if (NW + 1 > DW) begin
            // the saturation test 2|num| - den must not wrap
            $error("harris_qdiv: NW too large for DW (instance %m)");
            $finish;
        end
    end

    // ---- stage 0: bit 8, 512|num| >= 256 den: 2|num| - den; (den + 1) >> 1, (1 - den) >> 1
    reg  [RW-1:0] rem [0:QB-1];
    reg  [RW-2:0] yp  [0:QB-1];   // (den + 1) >> 1, subtracted if r >= 0
    reg  [RW-2:0] yn  [0:QB-1];   // (1 - den) >> 1, subtracted if r < 0
    reg           d0  [0:QB-1];   // den[0], the low bit of 2r -+ den
    reg  [QB-1:0] q   [0:QB-1];   // bits decided so far, in the low bits
    reg           sg  [0:QB-1];
    reg           zro [0:QB-1];
    wire [RW-1:0] den_x = {den[DW-1], den};
    wire [RW-1:0] one   = {{(RW-1){1'b0}}, 1'b1};
    wire [RW-1:0] dp1 = den_x + one;
    wire [RW-1:0] dn1 = one - den_x;
    always @(posedge clk) begin
        if (ce) begin
            rem[0] <= {{(RW-NW-1){1'b0}}, nmag, 1'b0} - den_x;
            yp[0]  <= dp1[RW-1:1];
            yn[0]  <= dn1[RW-1:1];
            d0[0]  <= den[0];
            q[0]   <= {QB{1'b0}};
            sg[0]  <= neg;
            zro[0] <= zero || den[DW-1] || den == {DW{1'b0}};
        end
    end

    // ---- stages 1..8: bits 7..0: 2r - den if r >= 0, else 2r + den
    genvar g;
    generate
        for (g = 0; g < QB - 1; g = g + 1) begin : g_bit
            wire          pos = !rem[g][RW-1];
            wire [RW-2:0] hi  = rem[g][RW-2:0] - (pos ? yp[g] : yn[g]);
            always @(posedge clk) begin
                if (ce) begin
                    rem[g+1] <= {hi, d0[g]};
                    yp[g+1]  <= yp[g];
                    yn[g+1]  <= yn[g];
                    d0[g+1]  <= d0[g];
                    q[g+1]   <= {q[g][QB-2:0], pos};
                    sg[g+1]  <= sg[g];
                    zro[g+1] <= zro[g];
                end
            end
        end
    endgenerate

    // ---- stage 9: min(128, (q + 1) >> 1) = a + b (a = q >> 1, b = q[0]), its sign folded
    // into the same adder: -(a + b) = ~a + (1 - b)
    wire [QB-1:0] qf  = {q[QB-1][QB-2:0], !rem[QB-1][RW-1]};
    wire          sat = qf[8];
    wire [7:0]    a   = zro[QB-1] ? 8'd0 : sat ? 8'd128 : {1'b0, qf[7:1]};
    wire          b   = !zro[QB-1] && !sat && qf[0];
    wire          ng  = !zro[QB-1] && sg[QB-1];
    always @(posedge clk) begin
        if (ce) off <= $signed(({8'd0, a} ^ {16{ng}}) + {15'd0, b ^ ng});
    end
    wire unused_ok = &{1'b0, yp[QB-1], yn[QB-1], d0[QB-1], dp1[0], dn1[0]};
endmodule

`resetall
