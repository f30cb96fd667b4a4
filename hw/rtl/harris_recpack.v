`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_recpack: harris_core's record packer (SPEC.md §6). The NMS's corner fields (its
// column, row and score) and the slot's control bits wait beside the sub-pixel fit
// (LATENCY_FIT slots: the control bits reset, the fields in shift registers) and meet
// its offsets; a corner record is packed from them, the end-of-frame record from the
// frame controller's fields, and the FIFO word is the one pushed, with its end-of-frame
// flag on top.
module harris_recpack (
    input  wire               clk,
    input  wire               rst,          // the datapath's reset (control bits)
    input  wire               ce,
    input  wire               corner,       // the NMS output is a live slot's corner
    input  wire [1:0]         ctl,          // the NMS output tag's {live, fin}
    input  wire [15:0]        cx,
    input  wire [15:0]        cy,
    input  wire signed [31:0] cscore,
    input  wire signed [15:0] off_x,        // the fit's offsets, LATENCY_FIT slots on
    input  wire signed [15:0] off_y,
    output wire               r_corner,     // a corner's fields meet its offsets
    output wire               r_fin,        // the fin slot leaves the fit
    input  wire               push_eof,     // else a corner record
    input  wire [15:0]        eof_status,
    input  wire [31:0]        eof_cycles,
    input  wire [31:0]        emitted,
    input  wire [31:0]        frame_no,
    output wire [128:0]       push_word
);
`include "harris_latency.vh"  // the parts' latencies (generated from spec.rs)
    localparam integer PAY_W = 1 + 16 + 16 + 32 + 2;
    wire [PAY_W-1:0] pay;
    // the control bits (corner, fin, live) reset; the record fields in shift registers
    pipe_delay #(.WIDTH(3), .DEPTH(LATENCY_FIT)) pay_c (
        .clk(clk), .rst(rst), .ce(ce),
        .din({corner, ctl}), .dout({pay[PAY_W-1], pay[1:0]})
    );
    pipe_shift #(.WIDTH(PAY_W-3), .DEPTH(LATENCY_FIT)) pay_d (
        .clk(clk), .ce(ce), .din({cx, cy, cscore}), .dout(pay[PAY_W-2:2])
    );
    assign r_corner = pay[PAY_W-1];
    wire [15:0] r_cx     = pay[PAY_W-2 -: 16];
    wire [15:0] r_cy     = pay[PAY_W-18 -: 16];
    wire [31:0] r_score  = pay[33:2];
    assign r_fin    = pay[0] && pay[1];

    wire [127:0] corner_rec = {8'hC1, 24'd0, r_score, off_y, off_x, r_cy, r_cx};
    wire [127:0] eof_rec    = {8'hEF, 8'd1, eof_status, eof_cycles, emitted, frame_no};
    assign push_word = push_eof ? {1'b1, eof_rec} : {1'b0, corner_rec};
endmodule

`resetall
