`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_products: G = rsym(I, 3) and the second-moment products Gx^2, Gy^2, Gx*Gy
// (SPEC.md §3 row 2). G fits 17 bits signed, so each product is one DSP48E1 (25x18).
module harris_products #(
    parameter integer TAG_W = 34  // slot tag bits
) (
    input  wire                clk,
    input  wire                rst,
    input  wire                ce,
    input  wire signed [19:0]  ix,
    input  wire signed [19:0]  iy,
    input  wire [TAG_W-1:0]    tag_in,
    output reg  [30:0]         pxx,    // Gx^2 < 2^31
    output reg  [30:0]         pyy,
    output reg  signed [31:0]  pxy,
    output wire [TAG_W-1:0]    tag_out
);
    localparam integer LATENCY = 3;  // G, the multiply, its output register

    // rsym(v, 3) = sign(v) * ((|v| + 4) >> 3)
    /* verilator lint_off UNUSEDSIGNAL */  // q < 2^17 by the bounds of §3
    function signed [17:0] rsym3(input signed [19:0] v);
        reg [19:0] mag;
        reg [19:0] q;
        begin
            mag = v[19] ? (~v + 20'd1) : v;
            q = (mag + 20'd4) >> 3;
            rsym3 = v[19] ? -$signed(q[17:0]) : $signed(q[17:0]);
        end
    endfunction
    /* verilator lint_on UNUSEDSIGNAL */

    reg signed [17:0] gx, gy;
    always @(posedge clk) begin
        if (ce) begin
            gx <= rsym3(ix);
            gy <= rsym3(iy);
        end
    end

    reg signed [35:0] mxx, myy, mxy;
    always @(posedge clk) begin
        if (ce) begin
            mxx <= gx * gx;
            myy <= gy * gy;
            mxy <= gx * gy;
            pxx <= mxx[30:0];
            pyy <= myy[30:0];
            pxy <= mxy[31:0];
        end
    end
    wire unused_ok = &{1'b0, mxx[35:31], myy[35:31], mxy[35:32]};

    pipe_delay #(.WIDTH(TAG_W), .DEPTH(LATENCY)) tag_d (
        .clk(clk), .rst(rst), .ce(ce), .din(tag_in), .dout(tag_out)
    );
endmodule

`resetall
