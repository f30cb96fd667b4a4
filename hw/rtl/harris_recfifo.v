`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_recfifo: the record FIFO between harris_core's record packer and its serializer:
// DEPTH words of WIDTH bits (a 128-bit record and its end-of-frame flag), first word first.
// A word pushed is at the head the next cycle (LATENCY_RECFIFO). Its count is a register,
// and count +- 1 are formed from it, so that push and pop only select; `nonempty` is a
// register too (count != 0, by its next value), so that the serializer's pop starts at one. `room` tells the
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
    output reg              nonempty,    // fifo_count != 0, a register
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
    // count +- 1 as plain logic (bit i flips when the bits below are all 1, all 0): a
    // carry chain would sit behind push and pop
    wire [AW:0]      fifo_inc, fifo_dec;
    genvar gi;
    generate
        for (gi = 0; gi <= AW; gi = gi + 1) begin : g_incdec
            if (gi == 0) begin : g_lsb
                assign fifo_inc[0] = !fifo_count[0];
                assign fifo_dec[0] = !fifo_count[0];
            end else begin : g_bit
                assign fifo_inc[gi] = fifo_count[gi] ^ (&fifo_count[gi-1:0]);
                assign fifo_dec[gi] = fifo_count[gi] ^ !(|fifo_count[gi-1:0]);
            end
        end
    endgenerate

    assign head     = fifo_mem[rd_ptr];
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
            nonempty   <= 1'b0;
        end else begin
            if (push) wr_ptr <= wr_ptr + 1'b1;
            if (pop) rd_ptr <= rd_ptr + 1'b1;
            // count +- 1 are formed from the register, so that push and pop only select
            if (push && !pop) fifo_count <= fifo_inc;
            if (pop && !push) fifo_count <= fifo_dec;
            room       <= fifo_count <= FIFO_ROOM;
            // != 0 after this cycle: a push, or a word left after the pop
            nonempty   <= push || (pop ? fifo_count != 1 : fifo_count != 0);
        end
    end
endmodule

`resetall
