`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_recfifo: the record FIFO between harris_core's record packer and its serializer:
// DEPTH words of WIDTH bits (a 128-bit record and its end-of-frame flag), first word first.
// A word pushed is at the head the next cycle (LATENCY_RECFIFO). Its count is a register,
// and count +- 1 are formed from it, so that push and pop only select. `room` tells the
// frame controller that the records still in flight fit: it is one cycle old, so it
// leaves one entry more than the pipeline can push in a cycle (DEPTH - 3 words or fewer);
// `room_nx` is its next value, for the predicted datapath enable. The caller never pushes
// into a full FIFO without a pop in the same cycle (harris_core_live fifo proves it), nor
// pops an empty one.
module harris_recfifo #(
    parameter integer WIDTH = 129,
    parameter integer DEPTH = 32     // a power of 2, >= 4
) (
    input  wire             clk,
    input  wire             rst,
    input  wire             push,
    input  wire [WIDTH-1:0] push_word,
    input  wire             pop,
    output wire [WIDTH-1:0] head,        // the oldest word (valid while nonempty)
    output wire             nonempty,
    output wire             not_full,
    output reg              room,        // DEPTH - 3 words or fewer, last cycle
    output wire             room_nx      // room next cycle
);
    localparam integer AW = $clog2(DEPTH);

    initial begin
        if (DEPTH < 4 || (1 << AW) != DEPTH) begin
            $error("harris_recfifo: DEPTH must be a power of 2, >= 4 (instance %m)");
            $finish;
        end
    end

    localparam [AW:0] FIFO_FULL = DEPTH[AW:0];
    localparam integer FIFO_ROOM_I = DEPTH - 3;
    localparam [AW:0] FIFO_ROOM = FIFO_ROOM_I[AW:0];

    reg  [WIDTH-1:0] fifo_mem [0:DEPTH-1];
    reg  [AW-1:0]    wr_ptr, rd_ptr;
    reg  [AW:0]      fifo_count;
    wire [AW:0]      fifo_inc = fifo_count + 1'b1;
    wire [AW:0]      fifo_dec = fifo_count - 1'b1;

    assign head     = fifo_mem[rd_ptr];
    assign nonempty = fifo_count != 0;
    assign not_full = fifo_count < FIFO_FULL;
    assign room_nx  = rst || (fifo_count <= FIFO_ROOM);

    always @(posedge clk) begin
        if (push) fifo_mem[wr_ptr] <= push_word;
    end
    always @(posedge clk) begin
        if (rst) begin
            wr_ptr     <= {AW{1'b0}};
            rd_ptr     <= {AW{1'b0}};
            fifo_count <= {(AW+1){1'b0}};
            room       <= 1'b1;
        end else begin
            if (push) wr_ptr <= wr_ptr + 1'b1;
            if (pop) rd_ptr <= rd_ptr + 1'b1;
            // count +- 1 are formed from the register, so that push and pop only select
            if (push && !pop) fifo_count <= fifo_inc;
            if (pop && !push) fifo_count <= fifo_dec;
            room       <= fifo_count <= FIFO_ROOM;
        end
    end
endmodule

`resetall
