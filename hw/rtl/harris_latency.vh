// Generated from harrier-sim src/spec.rs: do not edit.
// Regenerate: cargo run -p harrier-sim --example regmap -- --write
// Cycles each part of the core adds to a frame without stalls (SPEC.md §6): the modules take
// theirs from here, harris_core sums them and stops elaboration unless the sum is
// SPEC_PIPE_LATENCY (spec::PIPE_LATENCY).
/* verilator lint_off UNUSEDPARAM */
localparam integer LATENCY_SKID = 1;  // axis_skid: an s_axis beat to the core's input register
localparam integer LATENCY_FRAME = 1;  // harris_frame: a frame's first beat waits for RUN
localparam integer LATENCY_FIN = 1;  // harris_frame: the flush slot that carries fin
localparam integer LATENCY_DERIV = 7;  // harris_deriv: Sobel-7 Ix, Iy
localparam integer LATENCY_PRODUCTS = 8;  // harris_products: G and the vertical pass of the products
localparam integer LATENCY_SMOOTH = 3;  // harris_smooth: the horizontal pass and the rounding
localparam integer LATENCY_SCORE = 11;  // harris_score: R and the region mask
localparam integer LATENCY_NMS = 10;  // harris_nms: threshold and 5x5 NMS
localparam integer LATENCY_FIT = 23;  // harris_fit: the sub-pixel fit (harris_qdiv inside)
localparam integer LATENCY_RECFIFO = 1;  // harris_recfifo: a record pushed to the FIFO's head
localparam integer LATENCY_SERIAL = 3;  // harris_serial: the head popped, then its two beats on m_axis
localparam integer SPEC_PIPE_LATENCY = 69;
/* verilator lint_on UNUSEDPARAM */
