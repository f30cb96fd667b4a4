`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_products: G = rsym(I, 3) (SPEC.md §3 row 2), a line buffer of G, and the
// vertical 1-D pass of the 5x5 binomial smoothing of the three products (§3 row 3):
//   vxx = sum_i w_i Gx_i^2,  vyy = sum_i w_i Gy_i^2,  vxy = sum_i w_i Gx_i Gy_i
// over the 5-row column of the slot (w = [1 4 6 4 1], rows oldest to newest).
// Storing G (2 x 17 bits a row, 4 rows: one 136-bit word per column) instead of the three
// products (94 bits a row) saves 232 bits a column, ~13 BRAM36 at 2048 columns, for 12
// more multipliers: the products of all 5 rows are formed after the line buffer, every
// cycle. Each sum is a systolic chain of 5 DSP48E1: element i multiplies (w_i G_i) by G_i
// (the weight is folded into the 25-bit A operand, |6G| < 2^18) and adds the partial sum
// of element i-1 (P cascade), with its operands delayed i cycles, so every multiply has
// its A/B, M and P registers and no adder sits outside a DSP. The sums are exact:
// |v| <= 16 * 40,800^2 < 2^35.
module harris_products #(
    parameter integer MAX_WIDTH = 2048,  // line-buffer depth; >= 16
    parameter integer AW        = 11,    // $clog2(MAX_WIDTH)
    parameter integer TAG_W     = 34     // slot tag bits; low AW the column, top 2 control
) (
    input  wire                clk,
    input  wire                rst,
    input  wire                ce,
    input  wire signed [19:0]  ix,
    input  wire signed [19:0]  iy,
    input  wire [TAG_W-1:0]    tag_in,
    output wire [35:0]         vxx,    // < 2^35, >= 0
    output wire [35:0]         vyy,
    output wire signed [35:0]  vxy,
    output wire [TAG_W-1:0]    tag_out
);
    // G 1 and its delay 1 (beside the line buffer's read of 2, from the slot's own
    // column), the 5-element chain 7 (skew 4, A/B, M, P)
    localparam integer LATENCY = 9;
    localparam integer GW = 17;  // |G| <= 40,800 < 2^16

    // ---- stage 0: rsym(v, 3) = sign(v) * ((|v| + 4) >> 3) = (v + 3 + [v >= 0]) >>> 3,
    // one adder (the negative case: -((-v + 4) >> 3) = ceil((v - 4) / 8) = floor((v + 3) / 8))
    reg  [AW-1:0]        a0, a1;
    wire signed [20:0]   rx3 = ix + 21'sd3 + $signed({20'd0, ~ix[19]});
    wire signed [20:0]   ry3 = iy + 21'sd3 + $signed({20'd0, ~iy[19]});
    reg  signed [GW-1:0] gx, gy, gx1, gy1;
    always @(posedge clk) begin
        if (ce) begin
            gx  <= rx3[19:3];   // |G| < 2^16 by the bounds of §3
            gy  <= ry3[19:3];
            gx1 <= gx;
            gy1 <= gy;
            a0  <= tag_in[AW-1:0];
            a1  <= a0;
        end
    end
    wire unused_r = &{1'b0, rx3[20], rx3[2:0], ry3[20], ry3[2:0]};

    // ---- the column of G, rows oldest (0) to newest (4): read with the slot's own
    // column, so the 2-cycle read ends with G delayed 1
    localparam integer RW = 2 * GW;
    wire [4*RW-1:0] col;
    line_buffer #(.DEPTH(MAX_WIDTH), .WIDTH(4*RW), .AW(AW), .READ_LATENCY(2)) lb (
        .clk(clk), .ce(ce),
        .raddr(tag_in[AW-1:0]), .rdata(col),
        .waddr(a1), .wdata({col[3*RW-1:0], gx1, gy1})
    );
    wire [RW-1:0] row [0:4];
    assign row[0] = col[4*RW-1:3*RW];
    assign row[1] = col[3*RW-1:2*RW];
    assign row[2] = col[2*RW-1:RW];
    assign row[3] = col[RW-1:0];
    assign row[4] = {gx1, gy1};

    // ---- stages 1..7: three systolic chains of 5 multiply-adds
    localparam integer PW = 37;
    wire signed [PW-1:0] pxx [0:5];
    wire signed [PW-1:0] pyy [0:5];
    wire signed [PW-1:0] pxy [0:5];
    assign pxx[0] = {PW{1'b0}};
    assign pyy[0] = {PW{1'b0}};
    assign pxy[0] = {PW{1'b0}};
    genvar r;
    generate
        for (r = 0; r < 5; r = r + 1) begin : g_row
            wire signed [GW-1:0] rx = row[r][RW-1:GW];
            wire signed [GW-1:0] ry = row[r][GW-1:0];
            // w_r G: 1, 4 and 6 as shifts and one adder
            wire signed [GW+2:0] wx, wy;
            if (r == 2) begin : g_w6
                assign wx = ({{2{rx[GW-1]}}, rx, 1'b0} + {rx[GW-1], rx, 2'b0});
                assign wy = ({{2{ry[GW-1]}}, ry, 1'b0} + {ry[GW-1], ry, 2'b0});
            end else if (r == 1 || r == 3) begin : g_w4
                assign wx = {rx[GW-1], rx, 2'b0};
                assign wy = {ry[GW-1], ry, 2'b0};
            end else begin : g_w1
                assign wx = {{3{rx[GW-1]}}, rx};
                assign wy = {{3{ry[GW-1]}}, ry};
            end
            // operands delayed r + 1 cycles; the last register is the DSP's A/B register
            reg signed [GW+2:0] dwx [0:r];
            reg signed [GW+2:0] dwy [0:r];
            reg signed [GW-1:0] dgx [0:r];
            reg signed [GW-1:0] dgy [0:r];
            integer j;
            always @(posedge clk) begin
                if (ce) begin
                    dwx[0] <= wx;
                    dwy[0] <= wy;
                    dgx[0] <= rx;
                    dgy[0] <= ry;
                    for (j = 1; j <= r; j = j + 1) begin
                        dwx[j] <= dwx[j-1];
                        dwy[j] <= dwy[j-1];
                        dgx[j] <= dgx[j-1];
                        dgy[j] <= dgy[j-1];
                    end
                end
            end
            reg signed [2*GW+2:0] mxx, myy, mxy;  // M registers
            reg signed [PW-1:0]   sxx, syy, sxy;  // P registers
            always @(posedge clk) begin
                if (ce) begin
                    mxx <= dwx[r] * dgx[r];
                    myy <= dwy[r] * dgy[r];
                    mxy <= dwx[r] * dgy[r];
                    sxx <= pxx[r] + mxx;
                    syy <= pyy[r] + myy;
                    sxy <= pxy[r] + mxy;
                end
            end
            assign pxx[r+1] = sxx;
            assign pyy[r+1] = syy;
            assign pxy[r+1] = sxy;
        end
    endgenerate
    assign vxx = pxx[5][35:0];
    assign vyy = pyy[5][35:0];
    assign vxy = pxy[5][35:0];
    wire unused_ok = &{1'b0, pxx[5][PW-1:36], pyy[5][PW-1:36], pxy[5][PW-1:36]};

    pipe_delay #(.WIDTH(TAG_W), .DEPTH(LATENCY), .RST_BITS(2)) tag_d (
        .clk(clk), .rst(rst), .ce(ce), .din(tag_in), .dout(tag_out)
    );
endmodule

`resetall
