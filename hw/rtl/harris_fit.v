`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_fit: the sub-pixel position of a corner (SPEC.md §5): the least-squares
// paraboloid a + bu + cv + du^2 + ev^2 + guv over the 3x3 scores, neighbours clamped
// from below at -f0, its five coefficient sums rounded to 14 significant bits of f0,
// the 2x2 solve, and one pipelined quantising divider shared by both quotients: corners
// of the 5x5 NMS are at least 3 slots apart, so the slot after a corner (never a corner
// itself) divides the corner's y while its own x is not needed. Latency 23 enabled cycles
// from a corner's window to both offsets (harris_core delays the record by as many).
// Every stage is at most one carry chain (or one shift, or one multiply) between
// registers, for timing closure. DSP use: seven multiplies of <= 21x18 bits, each with
// an M and a P register.
//
// Widths are those of SPEC.md §5's bounds at a corner (f <= f0 by the NMS, f0 > 0):
// |N| <= 6 f0, |D| <= 12 f0, |Q| <= 4 f0 (< 2^35), after rounding |n|, |q| < 2^17,
// |d| < 2^18, |num| < 2^38, |den| < 2^40. Other slots compute garbage, never used.
module harris_fit (
    input  wire                clk,
    input  wire                rst,   // clears the corner flags that time the divider's inputs
    input  wire                ce,
    input  wire [9*32-1:0]     win,   // f(u, v), index (v+1)*3 + (u+1), 32 bits each, signed
    input  wire [9*33-1:0]     wsum,  // f(u, v) + f(0, 0), 33 bits each, signed (the NMS's)
    input  wire                corner,  // this slot's window is a corner's (>= 3 slots apart)
    output reg  signed [15:0]  off_x, // 1/256 px
    output wire signed [15:0]  off_y
);
    localparam integer FIT_BITS = 14;  // harrier_sim::model::FIT_BITS
    localparam [4:0] FB = FIT_BITS[4:0];

    // corner flags beside stages 0..11 (cf[k]: stage k's registers hold a corner's slot);
    // from stage 2 on, a stage that holds a corner's operands keeps them for the slots
    // after it (its load is cf[k-1]): the next corner comes 3 slots later at the earliest
    reg [11:0] cf;
    always @(posedge clk) begin
        if (rst) cf <= 12'd0;
        else if (ce) cf <= {cf[10:0], corner};
    end

    // ---- stage 0: g = max(f, -f0) + f0 = max(f + f0, 0) in [0, 2 f0]: every kernel of
    // §5 sums to 0, so the sums of g are those of the clamped h; one add, and its sign
    // clears the register (a synchronous reset, no LUT); g(0, 0) = 2 f0 needs none
    wire signed [31:0] f0 = $signed(win[4*32 +: 32]);  // f(0, 0)
    wire        [31:0] fpos = f0[31] ? 32'd0 : f0;
    reg  [31:0]        gr [0:8];   // [4] unused
    reg  [30:0]        f0r;
    reg  [4:0]         sb0 [0:3];  // the shift s if byte j is f0's highest with a bit
    reg  [3:1]         nzb;        // byte j of f0 has a bit
    function [3:0] bitlen8(input [7:0] v);
        integer b;
        begin
            bitlen8 = 4'd0;
            for (b = 0; b < 8; b = b + 1)
                if (v[b]) bitlen8 = b[3:0] + 4'd1;
        end
    endfunction
    wire [32:0] fs [0:8];          // f + f0 (33 bits, signed)
    genvar gi;
    generate
        for (gi = 0; gi < 9; gi = gi + 1) begin : g_s
            assign fs[gi] = wsum[gi*33 +: 33];
        end
    endgenerate
    integer i;
    always @(posedge clk) begin
        if (ce) begin
            for (i = 0; i < 9; i = i + 1)
                // the clamp as the word's synchronous reset: one LUT (ce_dp & sign) on
                // its 32 R pins, both inputs registers, instead of a mask LUT a bit
                if (fs[i][32]) gr[i] <= 32'd0;
                else gr[i] <= fs[i][31:0];
            f0r <= f0[30:0];
            for (i = 0; i < 4; i = i + 1) begin
                sb0[i] <= shift_of(i, bitlen8(fpos[i*8 +: 8]));
                if (i > 0) nzb[i] <= fpos[i*8 +: 8] != 8'd0;
            end
        end
    end
    // s = max(bitlen(f0) - FIT_BITS, 0), bitlen(f0) = 8j + bitlen(byte j) of the highest
    // byte j that has a bit: each byte's candidate formed at stage 0, stage 1 selects
    function [4:0] shift_of(input integer j, input [3:0] blen);
        integer bl;
        begin
            bl = 8 * j + {28'd0, blen};   // <= 31: f0 < 2^31
            shift_of = (bl > FIT_BITS) ? bl[4:0] - FB : 5'd0;
        end
    endfunction
    wire unused_win = &{1'b0, win[9*32-1:5*32], win[4*32-1:0]};  // f0 alone: the sums are wsum
    wire [4:0] s0sel = nzb[3] ? sb0[3] : nzb[2] ? sb0[2] : nzb[1] ? sb0[1] : sb0[0];
    // g, zero-extended to the 36 bits of the sums (|D| < 2^35)
    wire [35:0] g [0:8];
    generate
        for (gi = 0; gi < 9; gi = gi + 1) begin : g_g
            if (gi == 4) begin : g_c
                assign g[gi] = {4'd0, f0r, 1'b0};  // 2 f0
            end else begin : g_n
                assign g[gi] = {4'd0, gr[gi]};
            end
        end
    endgenerate
    wire unused_g4 = &{1'b0, gr[4], fs[4]};

    // ---- stage 1: column sums (u = -1, 0, 1), row sums (v), the diagonal pairs; the shift
    // g index (v+1)*3 + (u+1); all below 3·2^32, so 36 bits carry them and the stage-2
    // differences (mod 2^36: every result is within +-2^35)
    reg [35:0] cm1, c0, cp1, rm1, r0, rp1, qa, qb;
    reg [4:0]  s1;
    always @(posedge clk) begin
        if (ce) begin
            cm1 <= g[0] + g[3] + g[6];
            c0  <= g[1] + g[4] + g[7];
            cp1 <= g[2] + g[5] + g[8];
            rm1 <= g[0] + g[1] + g[2];
            r0  <= g[3] + g[4] + g[5];
            rp1 <= g[6] + g[7] + g[8];
            qa  <= g[8] + g[0];
            qb  <= g[2] + g[6];
            s1  <= s0sel;
        end
    end

    // ---- stage 2: the five exact sums Nx, Ny, Dx, Dy, Q (SPEC.md §5), in the order
    // v[0..4] = nx, ny, dx, dy, q, held for the three slots of the rounding lanes; the
    // rounding constants of rsym by s:
    // rsym(v, s) = (v + 2^(s-1) - [v < 0]) >> s (arithmetic), so kp = 2^(s-1), kn = kp - 1
    // (both 0 for s = 0, the identity)
    reg signed [35:0] v2 [0:4];
    reg [16:0] kp2, kn2;           // s <= 31 - 14 = 17
    reg [4:0]  s2;
    integer k;
    always @(posedge clk) begin
        if (ce && cf[1]) begin
            v2[0] <= cp1 - cm1;
            v2[1] <= rp1 - rm1;
            v2[2] <= (c0 << 1) - cm1 - cp1;
            v2[3] <= (r0 << 1) - rm1 - rp1;
            v2[4] <= qa - qb;
            for (k = 0; k < 17; k = k + 1) begin
                kp2[k] <= {27'd0, s1} == k + 1;
                kn2[k] <= {27'd0, s1} > k + 1;
            end
            s2 <= s1;
        end
    end

    // ---- stages 3..5: rsym at corner rate, two lanes over the corner's three slots:
    // lane A rounds q, nx, ny, lane B dx, dy (phase 0, 1, 2 = cf[2], cf[3], cf[4] at
    // stage 3). Stage 3 selects the lane's operand, stage 4 adds kp or kn (the select
    // folds into the adder's LUTs), stage 5 shifts by s (19 bits kept: |d| < 2^18).
    reg signed [35:0] ma3, mb3, ta4, tb4;
    reg [16:0]        kp3, kn3;
    reg [4:0]         s3;
    (* max_fanout = 24 *) reg [4:0] s4;   // the shift's select: replicated
    // ra5/rb5 are fabric registers, not folded into a DSP's B register (whose setup puts
    // the shift over 5.4 ns, hw/README.md): `keep` for synthesis only, since in the formal
    // jobs, which cut the fit's outputs, it would keep the whole datapath in the model
`ifdef FORMAL
    reg signed [18:0] ra5, rb5;
`else
    (* keep *) reg signed [18:0] ra5, rb5;
`endif
    /* verilator lint_off UNUSEDSIGNAL */  // (v + k) >> s is < 2^18 by the bounds of §5
    function signed [18:0] sra19(input signed [35:0] v, input [4:0] sh);
        reg signed [35:0] r;
        begin
            r = v >>> sh;
            sra19 = r[18:0];
        end
    endfunction
    /* verilator lint_on UNUSEDSIGNAL */
    always @(posedge clk) begin
        if (ce) begin
            ma3 <= cf[2] ? v2[4] : cf[3] ? v2[0] : v2[1];
            mb3 <= cf[2] ? v2[2] : v2[3];
            kp3 <= kp2;
            kn3 <= kn2;
            s3  <= s2;
            ta4 <= ma3 + $signed({19'd0, ma3[35] ? kn3 : kp3});
            tb4 <= mb3 + $signed({19'd0, mb3[35] ? kn3 : kp3});
            s4  <= s3;
            ra5 <= sra19(ta4, s4);
            rb5 <= sra19(tb4, s4);
        end
    end

    // ---- stages 6, 7: the lanes' results held: phase 0 (q, dx) with 3q and 9q, so that
    // 6·q·n = 2·(3q)·n and 9·q² = (9q)·q are one multiply each, and dx > 0; phase 1
    // (nx, dy); phase 2 (ny) is lane A's register itself in the slot of the products
    wire signed [17:0] qa5 = ra5[17:0];
    reg signed [17:0] q6, nx7;
    reg signed [18:0] dx6, dy7;
    reg signed [19:0] q3_6;        // |3q| < 2^18
    reg signed [20:0] q9_6;        // |9q| < 2^20
    reg               dxpos6;
    always @(posedge clk) begin
        if (ce && cf[5]) begin
            q6     <= qa5;
            dx6    <= rb5;
            q3_6   <= {{2{qa5[17]}}, qa5} + {qa5[17], qa5, 1'b0};
            q9_6   <= {{3{qa5[17]}}, qa5} + {qa5, 3'b000};
            dxpos6 <= !rb5[18] && rb5 != 19'sd0;
        end
        if (ce && cf[6]) begin
            nx7 <= ra5[17:0];
            dy7 <= rb5;
        end
    end
    wire signed [17:0] ny7 = ra5[17:0];
    wire unused_ra5 = &{1'b0, ra5[18]};

    // ---- stages 8, 9: the seven products (DSP M and P registers); d·d (19x19) is split
    // by hand into two (dy = dyh·2^9 + dyl), so that no DSP-to-DSP cascade without a
    // register sits on a path
    wire signed [9:0] dyh = dy7[18:9];
    wire signed [9:0] dyl = {1'b0, dy7[8:0]};
    reg signed [36:0] m_dynx, m_dxny, p_dynx, p_dxny;
    reg signed [37:0] m_q3ny, m_q3nx, p_q3ny, p_q3nx;
    reg signed [28:0] m_dxdyh, m_dxdyl, p_dxdyh, p_dxdyl;
    reg signed [38:0] m_q9q, p_q9q;
    reg               dxpos8, dxpos9;
    always @(posedge clk) begin
        if (ce) begin
            m_dynx  <= dy7 * nx7;
            m_q3ny  <= q3_6 * ny7;
            m_dxny  <= dx6 * ny7;
            m_q3nx  <= q3_6 * nx7;
            m_dxdyh <= dx6 * dyh;
            m_dxdyl <= dx6 * dyl;
            m_q9q   <= q9_6 * q6;
            dxpos8  <= dxpos6;
            p_dynx  <= m_dynx;
            p_q3ny  <= m_q3ny;
            p_dxny  <= m_dxny;
            p_q3nx  <= m_q3nx;
            p_dxdyh <= m_dxdyh;
            p_dxdyl <= m_dxdyl;
            p_q9q   <= m_q9q;
            dxpos9  <= dxpos8;
        end
    end

    // ---- stage 10: the numerators 8·dy·nx + 2·(3q)·ny, 8·dx·ny + 2·(3q)·nx (< 2^38) and
    // dx·dy; num_y and dx > 0 held for the slot after the corner's (the y division)
    reg signed [39:0] num_x10, num_y10;
    reg signed [37:0] dd10;         // |dx·dy| < 2^36
    reg signed [38:0] q9q10;
    reg               dxpos10;
    always @(posedge clk) begin
        if (ce) begin
            num_x10 <= ({{3{p_dynx[36]}}, p_dynx} <<< 3) + ({{2{p_q3ny[37]}}, p_q3ny} <<< 1);
            dd10    <= ({{9{p_dxdyh[28]}}, p_dxdyh} <<< 9) + {{9{p_dxdyl[28]}}, p_dxdyl};
            q9q10   <= p_q9q;
        end
        if (ce && cf[9]) begin
            num_y10 <= ({{3{p_dxny[36]}}, p_dxny} <<< 3) + ({{2{p_q3nx[37]}}, p_q3nx} <<< 1);
            dxpos10 <= dxpos9;
        end
    end

    // ---- stage 11: den = 16·dx·dy - 9q² (held for both divisions) and |num|: x's in the
    // corner's slot, y's in the next (cf[11]: the slot before was the corner's)
    reg signed [40:0] den11;
    reg [37:0]        nmag11;
    reg               neg11, dxpos11;
    wire signed [39:0] nsel = cf[11] ? num_y10 : num_x10;
    wire        [39:0] nabs = (nsel ^ {40{nsel[39]}}) + {39'd0, nsel[39]};
    wire unused_nabs = &{1'b0, nabs[39:38]};
    always @(posedge clk) begin
        if (ce) begin
            nmag11 <= nabs[37:0];
            neg11  <= nsel[39];
        end
        if (ce && cf[10]) begin
            den11   <= ({{3{dd10[37]}}, dd10} <<< 4) - {{2{q9q10[38]}}, q9q10};
            dxpos11 <= dxpos10;
        end
    end

    // ---- stages 12..21: the shared divider (the no-maximum case, Dx' <= 0 or den <= 0,
    // is decided in its first stage)
    wire signed [15:0] q;
    harris_qdiv #(.NW(38), .DW(41)) div (
        .clk(clk), .ce(ce), .nmag(nmag11), .neg(neg11), .den(den11), .zero(!dxpos11), .off(q)
    );
    assign off_y = q;
    always @(posedge clk) begin
        if (ce) off_x <= q;
    end
endmodule

`resetall
