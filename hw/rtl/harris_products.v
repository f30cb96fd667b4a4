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
// cycle, as (m_i G_i) * G_i << s_i with w_i = m_i 2^s_i (m 1 or 3 in the 18-bit A operand,
// |3G| < 2^17), each in one DSP48E1 with its A/B, M and P registers (one MULT18X18D on an
// ECP5: no carry chain before M); the 5 weighted products of each sum meet in a registered
// adder tree (one adder a stage). Exact: |v| <= 16 * 40,800^2 < 2^35.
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
`include "harris_latency.vh"  // LATENCY_PRODUCTS: G 1 and its delay 1 (beside the line buffer's
    // read of 2, from the slot's own column), the multiplies 3 (A/B, M, P), the adder tree 3
    localparam integer LATENCY = LATENCY_PRODUCTS;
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

    // ---- stages 2..4: the 15 weighted products, (w G) * G, in DSP48E1 with A/B, M, P
    localparam integer PW = 37;
    wire signed [PW-1:0] qxx [0:4];
    wire signed [PW-1:0] qyy [0:4];
    wire signed [PW-1:0] qxy [0:4];
    genvar r;
    generate
        for (r = 0; r < 5; r = r + 1) begin : g_row
            wire signed [GW-1:0] rx = row[r][RW-1:GW];
            wire signed [GW-1:0] ry = row[r][GW-1:0];
            // w_r = m_r 2^s_r: the odd part m_r (1 or 3) in the A operand, |3G| < 2^17 so A
            // stays 18 bits (one 18x18 multiplier on an ECP5 as on the xc7's 25x18), and the
            // power of two a shift of the product into the P register (wiring, no adder)
            localparam integer SH = (r == 2) ? 1 : (r == 1 || r == 3) ? 2 : 0;
            wire signed [GW:0] wx, wy;
            if (r == 2) begin : g_w3
                assign wx = {rx[GW-1], rx} + {rx, 1'b0};
                assign wy = {ry[GW-1], ry} + {ry, 1'b0};
            end else begin : g_w1
                assign wx = {rx[GW-1], rx};
                assign wy = {ry[GW-1], ry};
            end
            reg signed [GW:0]     awx, awy;        // A registers
            reg signed [GW-1:0]   bgx, bgy;        // B registers
            reg signed [2*GW:0]   mxx, myy, mxy;   // M registers: m_r G G
            reg signed [PW-1:0]   pxx, pyy, pxy;   // P registers: w_r G G
            always @(posedge clk) begin
                if (ce) begin
                    awx <= wx;
                    awy <= wy;
                    bgx <= rx;
                    bgy <= ry;
                    mxx <= awx * bgx;
                    myy <= awy * bgy;
                    mxy <= awx * bgy;
                    pxx <= {{(PW-2*GW-1){mxx[2*GW]}}, mxx} << SH;
                    pyy <= {{(PW-2*GW-1){myy[2*GW]}}, myy} << SH;
                    pxy <= {{(PW-2*GW-1){mxy[2*GW]}}, mxy} << SH;
                end
            end
            assign qxx[r] = pxx;
            assign qyy[r] = pyy;
            assign qxy[r] = pxy;
        end
    endgenerate

    // ---- stages 5..7: sum of the 5 rows, (0 + 4) + (1 + 3), then + 2
    reg signed [PW-1:0] s04 [0:2];
    reg signed [PW-1:0] s13 [0:2];
    reg signed [PW-1:0] s2  [0:2];
    reg signed [PW-1:0] s4  [0:2];
    reg signed [PW-1:0] s5  [0:2];
    reg signed [PW-1:0] sv  [0:2];
    integer c;
    always @(posedge clk) begin
        if (ce) begin
            s04[0] <= qxx[0] + qxx[4];  s13[0] <= qxx[1] + qxx[3];  s2[0] <= qxx[2];
            s04[1] <= qyy[0] + qyy[4];  s13[1] <= qyy[1] + qyy[3];  s2[1] <= qyy[2];
            s04[2] <= qxy[0] + qxy[4];  s13[2] <= qxy[1] + qxy[3];  s2[2] <= qxy[2];
            for (c = 0; c < 3; c = c + 1) begin
                s4[c] <= s04[c] + s13[c];
                s5[c] <= s2[c];
                sv[c] <= s4[c] + s5[c];
            end
        end
    end
    assign vxx = sv[0][35:0];
    assign vyy = sv[1][35:0];
    assign vxy = sv[2][35:0];
    wire unused_ok = &{1'b0, sv[0][PW-1:36], sv[1][PW-1:36], sv[2][PW-1:36]};

    pipe_delay #(.WIDTH(TAG_W), .DEPTH(LATENCY), .RST_BITS(2)) tag_d (
        .clk(clk), .rst(rst), .ce(ce), .din(tag_in), .dout(tag_out)
    );
endmodule

`resetall
