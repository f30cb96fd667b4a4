`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_qdiv: the quantiser of the sub-pixel fit (SPEC.md §5), fully pipelined so that
// a corner can leave the NMS every slot:
//     off = 0                                                   if zero or den <= 0
//     off = sign(num) * min(128, floor((512|num| + den) / (2 den)))   (1/256 px), den > 0
// A restoring divider: the magnitude, then the dividend, then one stage tests the
// saturation (quotient >= 128), then one compare-subtract stage per remaining quotient bit
// (6..0), then the sign: 11 stages, each at most one carry chain and a select.
module harris_qdiv #(
    parameter integer NW = 41,  // bits of num (signed), |num| < 2^(NW-1)
    parameter integer DW = 42   // bits of den (signed)
) (
    input  wire                 clk,
    input  wire                 ce,
    input  wire signed [NW-1:0] num,
    input  wire signed [DW-1:0] den,
    input  wire                 zero,  // no maximum: the offset is 0 (so too if den <= 0)
    output reg  signed [15:0]   off    // -128 ..= 128
);
    localparam integer QB = 7;               // quotient bits below the saturation
    localparam integer RW = NW + 10 + 1;     // 512|num| + den, and 2 den << 7
    initial begin
        if (DW + 1 + QB > RW) begin
            $error("harris_qdiv: DW too large for NW (instance %m)");
            $finish;
        end
    end

    // ---- stage 0: magnitude, sign, the no-maximum case
    reg  [NW-1:0] nmag;
    reg  [DW-1:0] dena;
    reg           nega, zeroa;
    always @(posedge clk) begin
        if (ce) begin
            nmag  <= num[NW-1] ? -num : num;
            dena  <= den;
            nega  <= num[NW-1];
            zeroa <= zero || den <= 0;
        end
    end

    // ---- stage 1: numerator, divisor
    wire [RW-1:0] den_u = {{(RW-DW){1'b0}}, dena};
    reg  [RW-1:0] num0, den0;
    reg           neg0, zero0;
    always @(posedge clk) begin
        if (ce) begin
            num0  <= ({{(RW-NW){1'b0}}, nmag} << 9) + den_u;
            den0  <= den_u << 1;
            neg0  <= nega;
            zero0 <= zeroa;
        end
    end

    // ---- stage 2: saturation
    reg [RW-1:0] rem [0:QB];
    reg [RW-1:0] dvs [0:QB];
    reg [QB-1:0] q   [0:QB];
    reg          sat [0:QB];
    reg          neg [0:QB];
    reg          zro [0:QB];
    always @(posedge clk) begin
        if (ce) begin
            rem[0] <= num0;
            dvs[0] <= den0;
            q[0]   <= {QB{1'b0}};
            sat[0] <= num0 >= (den0 << QB);
            neg[0] <= neg0;
            zro[0] <= zero0;
        end
    end

    // ---- stages 3..9: quotient bits 6..0
    genvar g;
    generate
        for (g = 0; g < QB; g = g + 1) begin : g_bit
            localparam integer B = QB - 1 - g;
            wire [RW-1:0] sub = dvs[g] << B;
            wire          take = rem[g] >= sub;
            always @(posedge clk) begin
                if (ce) begin
                    rem[g+1] <= take ? rem[g] - sub : rem[g];
                    dvs[g+1] <= dvs[g];
                    q[g+1]   <= q[g] | (take ? (7'd1 << B) : 7'd0);
                    sat[g+1] <= sat[g];
                    neg[g+1] <= neg[g];
                    zro[g+1] <= zro[g];
                end
            end
        end
    endgenerate

    // ---- stage 10: saturation and sign
    wire [15:0] mag = sat[QB] ? 16'd128 : {9'd0, q[QB]};
    always @(posedge clk) begin
        if (ce) off <= zro[QB] ? 16'sd0 : (neg[QB] ? -$signed(mag) : $signed(mag));
    end
    wire unused_ok = &{1'b0, rem[QB], dvs[QB]};
endmodule

`resetall
