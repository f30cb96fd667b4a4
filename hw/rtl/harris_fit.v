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
// registers, for timing closure. DSP use: six multiplies of <= 20x20 bits, each with an M
// and a P register.
module harris_fit (
    input  wire                clk,
    input  wire                rst,   // clears the corner flag that selects the divider's input
    input  wire                ce,
    input  wire [9*32-1:0]     win,   // f(u, v), index (v+1)*3 + (u+1), 32 bits each, signed
    input  wire                corner,  // this slot's window is a corner's (>= 3 slots apart)
    output reg  signed [15:0]  off_x, // 1/256 px
    output wire signed [15:0]  off_y
);
    localparam integer FIT_BITS = 14;  // harrier_sim::model::FIT_BITS
    localparam [4:0] FB = FIT_BITS[4:0];

    function signed [36:0] e(input signed [31:0] a);
        e = {{5{a[31]}}, a};
    endfunction

    // ---- stage 0: clamp from below at -f0; bitlen(f0) of each byte
    wire signed [31:0] f0 = $signed(win[4*32 +: 32]);  // f(0, 0)
    wire signed [31:0] nf0 = -f0;
    // w > -f0 as w > ~f0 (= -f0 - 1): the compare does not wait for the negation; equal
    // for every f0 but -2^31, and a corner's f0 is above the threshold (>= 0)
    wire signed [31:0] nf0m1 = ~f0;
    wire        [31:0] fpos = f0[31] ? 32'd0 : f0;
    reg  signed [31:0] h [0:8];
    reg  [3:0]         blb [0:3];  // bitlen of byte j of f0 (0 ..= 8)
    function [3:0] bitlen8(input [7:0] v);
        integer b;
        begin
            bitlen8 = 4'd0;
            for (b = 0; b < 8; b = b + 1)
                if (v[b]) bitlen8 = b[3:0] + 4'd1;
        end
    endfunction
    integer i;
    always @(posedge clk) begin
        if (ce) begin
            for (i = 0; i < 9; i = i + 1)
                h[i] <= ($signed(win[i*32 +: 32]) > nf0m1 || i == 4) ? $signed(win[i*32 +: 32]) : nf0;
            for (i = 0; i < 4; i = i + 1) blb[i] <= bitlen8(fpos[i*8 +: 8]);
        end
    end
    // bitlen(f0): the highest byte that has a bit
    wire [4:0] bl1 = (blb[3] != 4'd0) ? 5'd24 + {1'b0, blb[3]}
                   : (blb[2] != 4'd0) ? 5'd16 + {1'b0, blb[2]}
                   : (blb[1] != 4'd0) ? 5'd8 + {1'b0, blb[1]}
                   : {1'b0, blb[0]};

    // ---- stage 1: column sums (u = -1, 0, 1), row sums (v), the diagonal pairs; the shift
    // h index (v+1)*3 + (u+1)
    reg signed [36:0] cm1, c0, cp1, rm1, r0, rp1, qa, qb;
    reg  [4:0]        s1;
    always @(posedge clk) begin
        if (ce) begin
            cm1 <= e(h[0]) + e(h[3]) + e(h[6]);
            c0  <= e(h[1]) + e(h[4]) + e(h[7]);
            cp1 <= e(h[2]) + e(h[5]) + e(h[8]);
            rm1 <= e(h[0]) + e(h[1]) + e(h[2]);
            r0  <= e(h[3]) + e(h[4]) + e(h[5]);
            rp1 <= e(h[6]) + e(h[7]) + e(h[8]);
            qa  <= e(h[8]) + e(h[0]);
            qb  <= e(h[2]) + e(h[6]);
            s1  <= (bl1 > FB) ? bl1 - FB : 5'd0;
        end
    end

    // ---- stage 2: the five exact sums Nx, Ny, Dx, Dy, Q (SPEC.md §5), in the order
    // v[0..4] = nx, ny, dx, dy, q
    reg signed [36:0] v2 [0:4];
    reg  [4:0]        s2;
    always @(posedge clk) begin
        if (ce) begin
            v2[0] <= cp1 - cm1;
            v2[1] <= rp1 - rm1;
            v2[2] <= (c0 <<< 1) - cm1 - cp1;
            v2[3] <= (r0 <<< 1) - rm1 - rp1;
            v2[4] <= qa - qb;
            s2    <= s1;
        end
    end

    // ---- stages 3..6: rsym by s (identity for s = 0): magnitude, + half, >> s, sign
    reg  [36:0] mag3 [0:4];
    reg  [36:0] rnd4 [0:4];
    reg  [19:0] sh5  [0:4];
    reg  signed [19:0] r6 [0:4];
    reg  [4:0]  neg3, neg4, neg5;
    reg  [36:0] half3;
    reg  [4:0]  s3, s4;
    /* verilator lint_off UNUSEDSIGNAL */  // the sum >> s is < 2^19 by the bounds of §5
    function [19:0] shr20(input [36:0] v, input [4:0] sh);
        reg [36:0] r;
        begin
            r = v >> sh;
            shr20 = r[19:0];
        end
    endfunction
    /* verilator lint_on UNUSEDSIGNAL */
    integer j;  // this block's own loop variable (one integer per clocked block: Yosys 0.71)
    always @(posedge clk) begin
        if (ce) begin
            for (j = 0; j < 5; j = j + 1) begin
                mag3[j] <= v2[j][36] ? -v2[j] : v2[j];
                neg3[j] <= v2[j][36];
                rnd4[j] <= mag3[j] + half3;
                neg4[j] <= neg3[j];
                sh5[j]  <= shr20(rnd4[j], s4);
                neg5[j] <= neg4[j];
                r6[j]   <= neg5[j] ? -$signed(sh5[j]) : $signed(sh5[j]);
            end
            half3 <= (37'd1 << s2) >> 1;
            s3 <= s2;
            s4 <= s3;
        end
    end
    // at SPEC.md §5's widths (|n|, |q| < 2^17, |d| < 2^18), so that d·n, q·n and q·q are
    // one DSP48E1 each (25x18); d·d (19x19) is split by hand into two (dy = dyh·2^9 + dyl),
    // so that no DSP-to-DSP cascade without a register sits on a path
    wire signed [17:0] nx2 = r6[0][17:0], ny2 = r6[1][17:0], q2 = r6[4][17:0];
    wire signed [18:0] dx2 = r6[2][18:0], dy2 = r6[3][18:0];
    wire unused_s = &{1'b0, s3, r6[0][19:18], r6[1][19:18], r6[4][19:18], r6[2][19], r6[3][19]};

    // ---- stages 7, 8: the six products (DSP M and P registers)
    wire signed [9:0] dyh = dy2[18:9];
    wire signed [9:0] dyl = {1'b0, dy2[8:0]};
    reg signed [39:0] m_dynx, m_qny, m_dxny, m_qnx, m_qq;
    reg signed [39:0] p_dynx, p_qny, p_dxny, p_qnx, p_qq;
    reg signed [28:0] m_dxdyh, m_dxdyl, p_dxdyh, p_dxdyl;
    reg               dxpos_m, dxpos8;
    always @(posedge clk) begin
        if (ce) begin
            m_dynx <= dy2 * nx2;
            m_qny  <= q2 * ny2;
            m_dxny <= dx2 * ny2;
            m_qnx  <= q2 * nx2;
            m_dxdyh <= dx2 * dyh;
            m_dxdyl <= dx2 * dyl;
            m_qq   <= q2 * q2;
            dxpos_m <= dx2 > 19'sd0;
            p_dynx <= m_dynx;
            p_qny  <= m_qny;
            p_dxny <= m_dxny;
            p_qnx  <= m_qnx;
            p_dxdyh <= m_dxdyh;
            p_dxdyl <= m_dxdyl;
            p_qq   <= m_qq;
            dxpos8 <= dxpos_m;
        end
    end

    // ---- stages 9, 10: numerators and denominator, one adder each
    function signed [44:0] x45(input signed [39:0] a);
        x45 = {{5{a[39]}}, a};
    endfunction
    reg signed [44:0] a_x, b_x, a_y, b_y, a_d, b_d;
    reg signed [44:0] num_x, num_y, den;
    reg               dxpos9, dxpos10;
    always @(posedge clk) begin
        if (ce) begin
            a_x <= x45(p_dynx) <<< 3;
            b_x <= (x45(p_qny) <<< 2) + (x45(p_qny) <<< 1);
            a_y <= x45(p_dxny) <<< 3;
            b_y <= (x45(p_qnx) <<< 2) + (x45(p_qnx) <<< 1);
            a_d <= ({{16{p_dxdyh[28]}}, p_dxdyh} <<< 13) + ({{16{p_dxdyl[28]}}, p_dxdyl} <<< 4);
            b_d <= (x45(p_qq) <<< 3) + x45(p_qq);
            dxpos9 <= dxpos8;
            num_x <= a_x + b_x;
            num_y <= a_y + b_y;
            den   <= a_d - b_d;
            dxpos10 <= dxpos9;
        end
    end

    // ---- stages 11..22: the shared divider, x in the corner's slot, y in the next one
    // (the no-maximum case, Dx' <= 0 or den <= 0, is decided in its first stage)
    reg  [10:0]        cf;          // corner flags beside stages 0..10
    reg                cf11;        // the slot before the divider's was a corner
    reg  signed [44:0] num_y11, den11;
    reg                zero11;
    always @(posedge clk) begin
        if (ce) begin
            cf      <= {cf[9:0], corner};
            num_y11 <= num_y;
            den11   <= den;
            zero11  <= !dxpos10;
        end
    end
    // cf11 a flip-flop with a reset, not the end of cf's SRL: it selects 90 bits
    always @(posedge clk) begin
        if (rst) cf11 <= 1'b0;
        else if (ce) cf11 <= cf[10];
    end
    wire signed [44:0] d_num = cf11 ? num_y11 : num_x;
    wire signed [44:0] d_den = cf11 ? den11 : den;
    wire               d_zero = cf11 ? zero11 : !dxpos10;
    wire signed [15:0] q;
    harris_qdiv #(.NW(45), .DW(45)) div (
        .clk(clk), .ce(ce), .num(d_num), .den(d_den), .zero(d_zero), .off(q)
    );
    assign off_y = q;
    always @(posedge clk) begin
        if (ce) off_x <= q;
    end
endmodule

`resetall
