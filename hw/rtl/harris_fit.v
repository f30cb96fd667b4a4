`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_fit: the sub-pixel position of a corner (SPEC.md §5): the least-squares
// paraboloid a + bu + cv + du^2 + ev^2 + guv over the 3x3 scores, neighbours clamped
// from below at -f0, its five coefficient sums rounded to 14 significant bits of f0,
// the 2x2 solve, and two pipelined quantising dividers. One corner per slot; latency
// 16 enabled cycles. DSP use: six multiplies of <= 20x20 bits, each with an output register.
module harris_fit (
    input  wire                clk,
    input  wire                ce,
    input  wire [9*32-1:0]     win,   // f(u, v), index (v+1)*3 + (u+1), 32 bits each, signed
    output wire signed [15:0]  off_x, // 1/256 px
    output wire signed [15:0]  off_y
);
    localparam integer FIT_BITS = 14;  // harrier_sim::model::FIT_BITS
    // latency: 6 stages, then the divider's 10 (harris_core delays the record by 16)
    localparam [4:0] FB = FIT_BITS[4:0];

    function signed [36:0] e(input signed [31:0] a);
        e = {{5{a[31]}}, a};
    endfunction

    // ---- stage 0: clamp from below at -f0, and the rounding shift
    wire signed [31:0] f0 = $signed(win[4*32 +: 32]);  // f(0, 0)
    wire signed [31:0] nf0 = -f0;
    reg  signed [31:0] h [0:8];
    reg  [4:0]         s0;
    function [4:0] bitlen(input [31:0] v);
        integer b;
        begin
            bitlen = 5'd0;
            for (b = 0; b < 31; b = b + 1)
                if (v[b]) bitlen = b[4:0] + 5'd1;
        end
    endfunction
    wire [4:0] bl = bitlen(f0[31] ? 32'd0 : f0);
    integer i;
    always @(posedge clk) begin
        if (ce) begin
            for (i = 0; i < 9; i = i + 1)
                h[i] <= ($signed(win[i*32 +: 32]) > nf0 || i == 4) ? $signed(win[i*32 +: 32]) : nf0;
            s0 <= (bl > FB) ? bl - FB : 5'd0;
        end
    end

    // ---- stage 1: the five exact sums. h index (v+1)*3 + (u+1)
    wire signed [36:0] nx_c = (e(h[2]) - e(h[0])) + (e(h[5]) - e(h[3])) + (e(h[8]) - e(h[6]));
    wire signed [36:0] ny_c = (e(h[6]) - e(h[0])) + (e(h[7]) - e(h[1])) + (e(h[8]) - e(h[2]));
    wire signed [36:0] dx_c = ((e(h[1]) <<< 1) - e(h[0]) - e(h[2]))
                            + ((e(h[4]) <<< 1) - e(h[3]) - e(h[5]))
                            + ((e(h[7]) <<< 1) - e(h[6]) - e(h[8]));
    wire signed [36:0] dy_c = ((e(h[3]) <<< 1) - e(h[0]) - e(h[6]))
                            + ((e(h[4]) <<< 1) - e(h[1]) - e(h[7]))
                            + ((e(h[5]) <<< 1) - e(h[2]) - e(h[8]));
    wire signed [36:0] q_c  = e(h[8]) + e(h[0]) - e(h[2]) - e(h[6]);
    reg  signed [36:0] nx1, ny1, dx1, dy1, q1;
    reg  [4:0]         s1;
    always @(posedge clk) begin
        if (ce) begin
            nx1 <= nx_c; ny1 <= ny_c; dx1 <= dx_c; dy1 <= dy_c; q1 <= q_c;
            s1 <= s0;
        end
    end

    // ---- stage 2: rsym by s (identity for s = 0)
    /* verilator lint_off UNUSEDSIGNAL */  // r[36:20] is zero by the bounds of §5
    function signed [19:0] rsv(input signed [36:0] v, input [4:0] sh);
        reg [36:0] mag;
        reg [36:0] r;
        begin
            mag = v[36] ? (~v + 37'd1) : v;
            r = (mag + ((37'd1 << sh) >> 1)) >> sh;
            rsv = v[36] ? -$signed(r[19:0]) : $signed(r[19:0]);
        end
    endfunction
    /* verilator lint_on UNUSEDSIGNAL */
    reg signed [19:0] nx2, ny2, dx2, dy2, q2;
    always @(posedge clk) begin
        if (ce) begin
            nx2 <= rsv(nx1, s1); ny2 <= rsv(ny1, s1);
            dx2 <= rsv(dx1, s1); dy2 <= rsv(dy1, s1);
            q2  <= rsv(q1, s1);
        end
    end

    // ---- stage 3: the six products
    reg signed [39:0] m_dynx, m_qny, m_dxny, m_qnx, m_dxdy, m_qq;
    reg signed [39:0] p_dynx, p_qny, p_dxny, p_qnx, p_dxdy, p_qq;
    reg               dxpos_m, dxpos3;
    always @(posedge clk) begin
        if (ce) begin
            m_dynx <= dy2 * nx2;
            m_qny  <= q2 * ny2;
            m_dxny <= dx2 * ny2;
            m_qnx  <= q2 * nx2;
            m_dxdy <= dx2 * dy2;
            m_qq   <= q2 * q2;
            dxpos_m <= dx2 > 20'sd0;
            p_dynx <= m_dynx;
            p_qny  <= m_qny;
            p_dxny <= m_dxny;
            p_qnx  <= m_qnx;
            p_dxdy <= m_dxdy;
            p_qq   <= m_qq;
            dxpos3 <= dxpos_m;
        end
    end

    // ---- stage 4: numerators, denominator, the no-maximum case
    reg signed [44:0] num_x, num_y, den;
    reg               zero4;
    wire signed [44:0] den_c = ({{5{p_dxdy[39]}}, p_dxdy} <<< 4) - ({{5{p_qq[39]}}, p_qq} <<< 3)
                             - {{5{p_qq[39]}}, p_qq};
    always @(posedge clk) begin
        if (ce) begin
            num_x <= ({{5{p_dynx[39]}}, p_dynx} <<< 3) + ({{5{p_qny[39]}}, p_qny} <<< 2)
                   + ({{5{p_qny[39]}}, p_qny} <<< 1);
            num_y <= ({{5{p_dxny[39]}}, p_dxny} <<< 3) + ({{5{p_qnx[39]}}, p_qnx} <<< 2)
                   + ({{5{p_qnx[39]}}, p_qnx} <<< 1);
            den   <= den_c;
            zero4 <= !dxpos3 || den_c <= 45'sd0;
        end
    end

    harris_qdiv #(.NW(45), .DW(45)) div_x (
        .clk(clk), .ce(ce), .num(num_x), .den(den), .zero(zero4), .off(off_x)
    );
    harris_qdiv #(.NW(45), .DW(45)) div_y (
        .clk(clk), .ce(ce), .num(num_y), .den(den), .zero(zero4), .off(off_y)
    );
endmodule

`resetall
