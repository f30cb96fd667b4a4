`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_serial: harris_core's records onto m_axis, two 64-bit beats each (SPEC.md §6):
// the low half first, then the high half, TLAST on an end-of-frame record's second beat
// (the word's top bit). The output register holds a beat until TREADY; the high half
// waits in a second register, so a record is popped only when both are free and the bus
// moves one beat a cycle. A word at the FIFO's head is popped in one cycle and its two
// beats follow in the next two (LATENCY_SERIAL = 3 cycles, both ends counted, when ready).
module harris_serial (
    input  wire         clk,
    input  wire         rst,
    input  wire [128:0] head,          // {end of frame, record[127:0]}
    input  wire         nonempty,
    output wire         pop,
    output wire [63:0]  m_axis_tdata,
    output wire [7:0]   m_axis_tkeep,
    output wire         m_axis_tvalid,
    input  wire         m_axis_tready,
    output wire         m_axis_tlast,
    output wire         done_set       // an end-of-frame record's last beat is taken
);
    reg         out_valid, out_last, hi_valid, hi_last;
    reg  [63:0] out_data, hi_data;
    wire out_free = !out_valid || m_axis_tready;
    assign pop = out_free && !hi_valid && nonempty;

    always @(posedge clk) begin
        if (rst) begin
            out_valid  <= 1'b0;
            hi_valid   <= 1'b0;
        end else begin
            if (out_free) begin
                if (hi_valid) begin
                    out_valid <= 1'b1;
                    hi_valid  <= 1'b0;
                end else begin
                    out_valid <= nonempty;
                    hi_valid  <= nonempty;
                end
            end
        end
    end
    // the data registers load whenever they may (out_free; the high half also !hi_valid),
    // what they hold while not valid being free: their enables are not behind nonempty
    // and pop (hw/synth/timing.sh)
    always @(posedge clk) begin
        if (out_free) begin
            out_data <= hi_valid ? hi_data : head[63:0];
            out_last <= hi_valid && hi_last;
            if (!hi_valid) begin
                hi_data <= head[127:64];
                hi_last <= head[128];
            end
        end
    end

    assign m_axis_tdata  = out_data;
    assign m_axis_tkeep  = 8'hff;
    assign m_axis_tvalid = out_valid;
    assign m_axis_tlast  = out_last;
    assign done_set      = out_valid && m_axis_tready && out_last;
endmodule

`resetall
