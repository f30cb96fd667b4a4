`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_smooth: the 5x5 binomial smoothing of the three products and the rounding
// S = rsym(sum, 15) (SPEC.md §3 row 3), as a factored convolution: four line buffers
// of (Pxx, Pyy, Pxy) in one 376-bit BRAM word per column, the vertical 1-D pass
// w = [1 4 6 4 1], then the horizontal 1-D pass over a 5-deep shift register. Taps are
// shifts and adds. The result belongs to the window whose newest product is the output
// tag's slot (centre 2 columns left, 2 rows up).
module harris_smooth #(
    parameter integer MAX_WIDTH = 2048,  // line-buffer depth; >= 16
    parameter integer AW        = 11,    // $clog2(MAX_WIDTH)
    parameter integer TAG_W     = 34
) (
    input  wire                clk,
    input  wire                rst,
    input  wire                ce,
    input  wire [30:0]         pxx,
    input  wire [30:0]         pyy,
    input  wire signed [31:0]  pxy,
    input  wire [TAG_W-1:0]    tag_in,
    output reg  [23:0]         sxx,   // <= 13,004,500
    output reg  [23:0]         syy,
    output reg  signed [24:0]  sxy,
    output wire [TAG_W-1:0]    tag_out
);
    localparam integer LATENCY = 4;
    localparam integer PW = 94;  // 31 + 31 + 32 bits per row

    wire [4*PW-1:0] col;
    reg  [PW-1:0]   p1;
    reg  [AW-1:0]   a1;
    line_buffer #(.DEPTH(MAX_WIDTH), .WIDTH(4*PW), .AW(AW)) lb (
        .clk(clk), .ce(ce),
        .raddr(tag_in[AW-1:0]), .rdata(col),
        .waddr(a1), .wdata({col[3*PW-1:0], p1})
    );
    always @(posedge clk) begin
        if (ce) begin
            p1 <= {pxx, pyy, pxy};
            a1 <= tag_in[AW-1:0];
        end
    end

    // rows oldest (0) to newest (4)
    wire [PW-1:0] row [0:4];
    assign row[0] = col[4*PW-1:3*PW];
    assign row[1] = col[3*PW-1:2*PW];
    assign row[2] = col[2*PW-1:PW];
    assign row[3] = col[PW-1:0];
    assign row[4] = p1;

    function signed [40:0] bin5(input signed [40:0] a, input signed [40:0] b,
                                input signed [40:0] c, input signed [40:0] d,
                                input signed [40:0] e);
        bin5 = a + (b <<< 2) + ((c <<< 2) + (c <<< 1)) + (d <<< 2) + e;
    endfunction

    wire signed [40:0] xx [0:4];
    wire signed [40:0] yy [0:4];
    wire signed [40:0] xy [0:4];
    genvar g;
    generate
        for (g = 0; g < 5; g = g + 1) begin : g_rows
            assign xx[g] = $signed({10'd0, row[g][93:63]});
            assign yy[g] = $signed({10'd0, row[g][62:32]});
            assign xy[g] = {{9{row[g][31]}}, row[g][31:0]};
        end
    endgenerate

    reg signed [40:0] vxx, vyy, vxy;  // < 16 * 2^31
    always @(posedge clk) begin
        if (ce) begin
            vxx <= bin5(xx[0], xx[1], xx[2], xx[3], xx[4]);
            vyy <= bin5(yy[0], yy[1], yy[2], yy[3], yy[4]);
            vxy <= bin5(xy[0], xy[1], xy[2], xy[3], xy[4]);
        end
    end

    reg signed [40:0] hxx [0:3];
    reg signed [40:0] hyy [0:3];
    reg signed [40:0] hxy [0:3];
    integer i;
    always @(posedge clk) begin
        if (ce) begin
            hxx[0] <= vxx; hyy[0] <= vyy; hxy[0] <= vxy;
            for (i = 1; i < 4; i = i + 1) begin
                hxx[i] <= hxx[i-1]; hyy[i] <= hyy[i-1]; hxy[i] <= hxy[i-1];
            end
        end
    end

    reg signed [40:0] txx, tyy, txy;  // < 256 * 2^31
    always @(posedge clk) begin
        if (ce) begin
            txx <= bin5(hxx[3], hxx[2], hxx[1], hxx[0], vxx);
            tyy <= bin5(hyy[3], hyy[2], hyy[1], hyy[0], vyy);
            txy <= bin5(hxy[3], hxy[2], hxy[1], hxy[0], vxy);
        end
    end

    // rsym(v, 15) = sign(v) * ((|v| + 2^14) >> 15)
    /* verilator lint_off UNUSEDSIGNAL */  // q < 2^25 by the bounds of §3
    function signed [25:0] rsym15(input signed [40:0] v);
        reg [40:0] mag;
        reg [40:0] q;
        begin
            mag = v[40] ? (~v + 41'd1) : v;
            q = (mag + 41'd16384) >> 15;
            rsym15 = v[40] ? -$signed(q[25:0]) : $signed(q[25:0]);
        end
    endfunction
    /* verilator lint_on UNUSEDSIGNAL */

    wire signed [25:0] rxx = rsym15(txx);
    wire signed [25:0] ryy = rsym15(tyy);
    wire signed [25:0] rxy = rsym15(txy);
    always @(posedge clk) begin
        if (ce) begin
            sxx <= rxx[23:0];
            syy <= ryy[23:0];
            sxy <= rxy[24:0];
        end
    end
    wire unused_ok = &{1'b0, rxx[25:24], ryy[25:24], rxy[25]};

    pipe_delay #(.WIDTH(TAG_W), .DEPTH(LATENCY)) tag_d (
        .clk(clk), .rst(rst), .ce(ce), .din(tag_in), .dout(tag_out)
    );
endmodule

`resetall
