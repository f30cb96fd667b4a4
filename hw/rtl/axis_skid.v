`resetall
`timescale 1ns / 1ps
`default_nettype none

// axis_skid: a two-entry AXI4-Stream register slice (skid buffer) with registered
// tready, so that no combinational path runs from m_axis_tready to s_axis_tready
// (STYLE.md; the structure of verilog-axis' axis_register, REG_TYPE = 2). Full
// throughput: one beat per cycle while both sides are ready.
module axis_skid #(
    parameter integer DATA_WIDTH = 8  // TDATA bits; >= 1
) (
    input  wire                  clk,
    input  wire                  rst,
    input  wire [DATA_WIDTH-1:0] s_axis_tdata,
    input  wire                  s_axis_tvalid,
    output wire                  s_axis_tready,
    input  wire                  s_axis_tlast,
    output wire [DATA_WIDTH-1:0] m_axis_tdata,
    output wire                  m_axis_tvalid,
    output wire                  m_axis_tvalid_next,  // m_axis_tvalid of the next cycle
    output wire                  m_axis_tvalid_take,  // the same if m_axis_tready is high now
    output wire                  m_axis_tvalid_hold,  // the same if m_axis_tready is low now
    input  wire                  m_axis_tready,
    output wire                  m_axis_tlast
);
    initial begin
        if (DATA_WIDTH < 1) begin
            $error("axis_skid: DATA_WIDTH must be >= 1 (instance %m)");
            $finish;
        end
    end

    reg                  s_ready_reg;
    reg [DATA_WIDTH-1:0] m_data_reg, temp_data_reg;
    reg                  m_last_reg, temp_last_reg;
    reg                  m_valid_reg, temp_valid_reg;
    reg                  m_valid_next, temp_valid_next;
    reg                  in_to_out, in_to_temp, temp_to_out;

    // ready next cycle if the output drains now, or nothing would be left in the way
    wire s_ready_early = m_axis_tready || (!temp_valid_reg && (!m_valid_reg || !s_axis_tvalid));

    always @(*) begin
        m_valid_next    = m_valid_reg;
        temp_valid_next = temp_valid_reg;
        in_to_out       = 1'b0;
        in_to_temp      = 1'b0;
        temp_to_out     = 1'b0;
        if (s_ready_reg) begin
            if (m_axis_tready || !m_valid_reg) begin
                m_valid_next = s_axis_tvalid;
                in_to_out    = 1'b1;
            end else begin
                temp_valid_next = s_axis_tvalid;
                in_to_temp      = 1'b1;
            end
        end else if (m_axis_tready) begin
            m_valid_next    = temp_valid_reg;
            temp_valid_next = 1'b0;
            temp_to_out     = 1'b1;
        end
    end

    always @(posedge clk) begin
        if (rst) begin
            s_ready_reg    <= 1'b0;
            m_valid_reg    <= 1'b0;
            temp_valid_reg <= 1'b0;
        end else begin
            s_ready_reg    <= s_ready_early;
            m_valid_reg    <= m_valid_next;
            temp_valid_reg <= temp_valid_next;
        end
        if (in_to_out) begin
            m_data_reg <= s_axis_tdata;
            m_last_reg <= s_axis_tlast;
        end else if (temp_to_out) begin
            m_data_reg <= temp_data_reg;
            m_last_reg <= temp_last_reg;
        end
        if (in_to_temp) begin
            temp_data_reg <= s_axis_tdata;
            temp_last_reg <= s_axis_tlast;
        end
    end

    assign s_axis_tready = s_ready_reg;
    assign m_axis_tdata  = m_data_reg;
    assign m_axis_tvalid = m_valid_reg;
    assign m_axis_tvalid_next = !rst && m_valid_next;
    // m_valid_next by m_axis_tready, both from registers and s_axis alone: a consumer that
    // knows its tready's cases can use them without waiting for tready
    assign m_axis_tvalid_take = !rst && (s_ready_reg ? s_axis_tvalid : temp_valid_reg);
    assign m_axis_tvalid_hold = !rst && (m_valid_reg || (s_ready_reg && s_axis_tvalid));
    assign m_axis_tlast  = m_last_reg;
endmodule

`resetall
