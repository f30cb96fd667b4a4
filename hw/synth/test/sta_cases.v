// Small designs with known answers for the static timing check (hw/synth/timing.sh
// --self-test): a registered 16-bit adder, which meets 166.67 MHz on any 7-series part, and a
// 32x32 multiply with a 64-bit add behind it and no pipeline register, which cannot; a
// register enabling 600 flip-flops, costed as an unreplicated net (> 4 ns) unless it carries
// max_fanout (then replicated, < 3 ns); a multiply straight from the input ports, timed from
// the register slice in front of them (it fails; a path the check ignored before).
`default_nettype none
module sta_fast (
    input  wire        clk,
    input  wire [15:0] a, b,
    output reg  [16:0] y
);
    reg [15:0] ra, rb;
    always @(posedge clk) begin
        ra <= a;
        rb <= b;
        y  <= ra + rb;
    end
endmodule

module sta_slow (
    input  wire        clk,
    input  wire [31:0] a, b,
    input  wire [63:0] c,
    output reg  [63:0] y
);
    reg [31:0] ra, rb;
    reg [63:0] rc;
    always @(posedge clk) begin
        ra <= a;
        rb <= b;
        rc <= c;
        y  <= ra * rb + rc;
    end
endmodule
module sta_fanout (
    input  wire         clk,
    input  wire         en,
    input  wire [599:0] d,
    output reg  [599:0] q
);
    reg en_q;
    always @(posedge clk) begin
        en_q <= en;
        if (en_q) q <= d;
    end
endmodule

module sta_fanout_rep (
    input  wire         clk,
    input  wire         en,
    input  wire [599:0] d,
    output reg  [599:0] q
);
    (* max_fanout = 300 *) reg en_q;
    always @(posedge clk) begin
        en_q <= en;
        if (en_q) q <= d;
    end
endmodule

module sta_port (
    input  wire        clk,
    input  wire [31:0] a, b,
    output reg  [63:0] y
);
    reg [63:0] p;
    always @(posedge clk) begin
        p <= a * b;
        y <= p;
    end
endmodule

`default_nettype wire
