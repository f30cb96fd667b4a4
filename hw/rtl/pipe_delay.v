`resetall
`timescale 1ns / 1ps
`default_nettype none

// pipe_delay: a clock-enabled shift register that carries side information (pixel
// position tags, valid flags, record payloads) alongside a datapath of fixed latency, so
// every stage of the Harris pipeline stays aligned with the slot it belongs to.
// Only the top RST_BITS bits (the control bits: live, fin, valid) are reset in every stage;
// the others are payload, left without reset so that the delay maps to SRL16E/SRLC32E,
// except the last stage, a reset flip-flop so that dout leaves a register, not an SRL.
module pipe_delay #(
    parameter integer WIDTH    = 8,     // bits carried; >= 1
    parameter integer DEPTH    = 1,     // latency in enabled cycles; >= 1
    parameter integer RST_BITS = WIDTH  // top bits cleared by rst; 0 ..= WIDTH
) (
    input  wire             clk,
    input  wire             rst,   // synchronous, clears the control bits of every stage
    input  wire             ce,    // advance one slot
    input  wire [WIDTH-1:0] din,
    output wire [WIDTH-1:0] dout
);
    initial begin
        if (WIDTH < 1 || DEPTH < 1 || RST_BITS < 0 || RST_BITS > WIDTH) begin
            $error("pipe_delay: need WIDTH, DEPTH >= 1 and 0 <= RST_BITS <= WIDTH (instance %m)");
            $finish;
        end
    end

    generate
        if (RST_BITS > 0) begin : g_ctrl
            reg [RST_BITS-1:0] c [0:DEPTH-1];
            integer i;
            always @(posedge clk) begin
                if (rst) begin
                    for (i = 0; i < DEPTH; i = i + 1) c[i] <= {RST_BITS{1'b0}};
                end else if (ce) begin
                    c[0] <= din[WIDTH-1 -: RST_BITS];
                    for (i = 1; i < DEPTH; i = i + 1) c[i] <= c[i-1];
                end
            end
            assign dout[WIDTH-1 -: RST_BITS] = c[DEPTH-1];
        end
        if (RST_BITS < WIDTH) begin : g_pay
            // stages 1 .. DEPTH-1 in shift registers; the last one a flip-flop with a reset,
            // which Yosys does not fold into the SRL: an SRL's clock-to-out (1.47 ns against
            // a flip-flop's 0.30) would otherwise start the logic that reads dout
            localparam integer PW = WIDTH - RST_BITS;
            wire [PW-1:0] last_in;
            if (DEPTH > 1) begin : g_srl
                reg [PW-1:0] p [0:DEPTH-2];
                integer i;
                always @(posedge clk) begin
                    if (ce) begin
                        p[0] <= din[PW-1:0];
                        for (i = 1; i < DEPTH - 1; i = i + 1) p[i] <= p[i-1];
                    end
                end
                assign last_in = p[DEPTH-2];
            end else begin : g_one
                assign last_in = din[PW-1:0];
            end
            reg [PW-1:0] q;
            always @(posedge clk) begin
                if (rst) q <= {PW{1'b0}};
                else if (ce) q <= last_in;
            end
            assign dout[PW-1:0] = q;
        end
    endgenerate
endmodule

`resetall
