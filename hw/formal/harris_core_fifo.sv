`default_nettype none
// harris_core: the record FIFO never overflows (no push into a full FIFO without a pop
// in the same cycle, whose read takes the old head first), for any input, any register
// writes (SOFT_RESET included), any TREADY and any corner pattern (the datapath's
// outputs are free, harris_core_live.sby). Proved by k-induction. The FIFO's count and
// strobes are internal: harris_core_live.sby drives the tap_* wires from the flattened
// core with `connect` (Yosys 0.71 resolves no hierarchical references).
module harris_core_fifo #(
    // non-square (a width/height swap fails) and short legal frames (2x2 up: the covers
    // reach a legal frame's end); hw/README.md, "Formal properties"
    parameter integer MAX_WIDTH  = 32,
    parameter integer MAX_HEIGHT = 16,
    parameter integer MIN_SIZE   = 2,
    parameter integer FIFO_DEPTH = 4,
    parameter integer NMS_LOG    = 1
) (
    `include "harris_core_ports.vh"
);
    localparam integer FAW = $clog2(FIFO_DEPTH);
    `include "harris_core_dut.vh"

    reg past_valid = 1'b0;
    always @(posedge clk) past_valid <= 1'b1;
    always @(*) assume (rst == !past_valid);

    // driven by `connect` in harris_core_live.sby
    wire [FAW:0] tap_fifo_count;
    wire         tap_push, tap_pop;
    always @(*) if (!rst) begin
        no_overflow: assert (!(tap_push && !tap_pop && tap_fifo_count == FIFO_DEPTH));
        count_ok:    assert (tap_fifo_count <= FIFO_DEPTH);
    end
    always @(posedge clk) if (past_valid && !rst) begin
        cover (tap_fifo_count == FIFO_DEPTH);                 // it does fill
        cover (tap_fifo_count == FIFO_DEPTH && tap_pop);    // and drains from full
    end
endmodule
