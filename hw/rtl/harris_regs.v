`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_regs: the register file of one Harris core (SPEC.md §8), behind the strobe
// interface of axil_slave. Offsets, reset values and field positions come from
// harris_regs.vh, generated from sim-backend/src/regs.rs (the one source of truth).
//
//   0x00 ID  0x04 VERSION  0x08 CAPS  0x0C MAX_SIZE          read-only constants
//   0x10 CONTROL  ENABLE, IRQ_EN (RW), SOFT_RESET, CLEAR_COUNTERS (write 1: pulse, read 0)
//   0x14 STATUS   BUSY, DONE (RW1C), OVERFLOW, SHORT_FRAME, LONG_FRAME, BAD_CONFIG, ABORTED
//   0x18 WIDTH 0x1C HEIGHT 0x20 THRESHOLD 0x24 K 0x28 MAX_CORNERS   (RW, latched per frame)
//   0x2C FRAMES 0x30 CORNERS 0x34 DETECTED 0x38 CYCLES 0x3C SIZE_ERRORS   (RO counters)
// Unmapped offsets read 0 and ignore writes; writes to read-only registers are ignored.
module harris_regs #(
    parameter [31:0] CAPS_VALUE     = 32'h18050507,  // CAPS as built
    parameter [31:0] MAX_SIZE_VALUE = 32'h08000800,  // MAX_SIZE as built
    parameter integer MIN_SIZE      = 16             // smallest legal WIDTH, HEIGHT (harris_core's)
) (
    input  wire        clk,
    input  wire        rst,
    // strobe interface
    input  wire        reg_wr,
    input  wire [11:0] reg_waddr,
    input  wire [31:0] reg_wdata,
    input  wire [3:0]  reg_wstrb,
    input  wire [11:0] reg_raddr,
    output reg  [31:0] reg_rdata,
    // to the core
    output reg         ctrl_enable,
    output wire        ctrl_enable_nx,  // its next value (the frame controller's start)
    output reg         ctrl_irq_en,
    output reg         soft_reset,      // one-cycle pulse
    output wire        soft_reset_nx,   // its next value (the core's registered datapath reset)
    output reg         clear_counters,  // one-cycle pulse
    output reg  [15:0] cfg_width,
    output reg  [15:0] cfg_height,
    output reg  [31:0] cfg_threshold,
    output reg  [15:0] cfg_k,
    output reg  [31:0] cfg_max_corners,
    output wire        cfg_bad,         // WIDTH, HEIGHT or K out of range (SPEC.md), registered
    output wire        irq,
    // from the core
    input  wire        st_busy,
    input  wire        st_done_set,     // one-cycle pulse: an end-of-frame record was sent
    input  wire [4:0]  st_flags,        // last frame: {ABORTED, BAD_CONFIG, LONG, SHORT, OVERFLOW}
    input  wire [31:0] cnt_frames,
    input  wire [31:0] cnt_corners,
    input  wire [31:0] cnt_detected,
    input  wire [31:0] cnt_cycles,
    input  wire [31:0] cnt_size_errors
);
/* verilator lint_off UNUSEDPARAM */  // the generated map defines every field
`include "harris_regs.vh"
/* verilator lint_on UNUSEDPARAM */

    reg st_done;

    function [31:0] merge(input [31:0] old, input [31:0] wdata, input [3:0] strb);
        integer b;
        begin
            merge = old;
            for (b = 0; b < 4; b = b + 1)
                if (strb[b]) merge[8*b +: 8] = wdata[8*b +: 8];
        end
    endfunction

    wire [31:0] m_width = merge({16'd0, cfg_width}, reg_wdata, reg_wstrb);
    wire [31:0] m_height = merge({16'd0, cfg_height}, reg_wdata, reg_wstrb);
    wire [31:0] m_k = merge({16'd0, cfg_k}, reg_wdata, reg_wstrb);
    wire unused_m = &{1'b0, m_width[31:16], m_height[31:16], m_k[31:16]};

    // the range checks are registered with the values they check (not compared downstream:
    // that puts a carry chain between the registers and the frame start)
    localparam [15:0] MAX_W = MAX_SIZE_VALUE[15:0];
    localparam [15:0] MAX_H = MAX_SIZE_VALUE[31:16];
    localparam [15:0] MIN_S = MIN_SIZE[15:0];
    // v > c for a constant c, bit by bit from the top: plain logic that the LUT mapper
    // packs (a `>` becomes a carry chain behind the strobe merge)
    function gt_c(input [15:0] v, input [15:0] c);
        integer b;
        reg eq;
        begin
            gt_c = 1'b0;
            eq   = 1'b1;
            for (b = 15; b >= 0; b = b - 1) begin
                gt_c = gt_c || (eq && v[b] && !c[b]);
                eq   = eq && (v[b] == c[b]);
            end
        end
    endfunction
    function bad_size(input [15:0] v, input [15:0] max);
        bad_size = !gt_c(v, MIN_S - 16'd1) || gt_c(v, max);
    endfunction
    reg bad_w, bad_h, bad_k;
    assign cfg_bad = bad_w || bad_h || bad_k;
    wire wr_control = reg_wr && (reg_waddr & 12'hffc) == REG_CONTROL && reg_wstrb[0];
    assign ctrl_enable_nx = rst ? REG_CONTROL_RESET[CONTROL_ENABLE_LSB]
                          : wr_control ? reg_wdata[CONTROL_ENABLE_LSB] : ctrl_enable;
    assign soft_reset_nx = !rst && wr_control && reg_wdata[CONTROL_SOFT_RESET_LSB];

    always @(posedge clk) begin
        soft_reset     <= 1'b0;
        clear_counters <= 1'b0;
        if (rst) begin
            ctrl_enable     <= REG_CONTROL_RESET[CONTROL_ENABLE_LSB];
            ctrl_irq_en     <= REG_CONTROL_RESET[CONTROL_IRQ_EN_LSB];
            st_done         <= 1'b0;
            cfg_width       <= REG_WIDTH_RESET[15:0];
            cfg_height      <= REG_HEIGHT_RESET[15:0];
            bad_w           <= bad_size(REG_WIDTH_RESET[15:0], MAX_W);
            bad_h           <= bad_size(REG_HEIGHT_RESET[15:0], MAX_H);
            bad_k           <= REG_K_RESET[15:0] > 16'd16383;
            cfg_threshold   <= REG_THRESHOLD_RESET;
            cfg_k           <= REG_K_RESET[15:0];
            cfg_max_corners <= REG_MAX_CORNERS_RESET;
        end else begin
            if (st_done_set) st_done <= 1'b1;
            if (reg_wr) begin
                case (reg_waddr & 12'hffc)
                    REG_CONTROL: if (reg_wstrb[0]) begin
                        ctrl_enable    <= reg_wdata[CONTROL_ENABLE_LSB];
                        ctrl_irq_en    <= reg_wdata[CONTROL_IRQ_EN_LSB];
                        soft_reset     <= reg_wdata[CONTROL_SOFT_RESET_LSB];
                        clear_counters <= reg_wdata[CONTROL_CLEAR_COUNTERS_LSB];
                    end
                    REG_STATUS: if (reg_wstrb[0] && reg_wdata[STATUS_DONE_LSB] && !st_done_set)
                        st_done <= 1'b0;
                    REG_WIDTH: begin
                        cfg_width <= m_width[15:0];
                        bad_w     <= bad_size(m_width[15:0], MAX_W);
                    end
                    REG_HEIGHT: begin
                        cfg_height <= m_height[15:0];
                        bad_h      <= bad_size(m_height[15:0], MAX_H);
                    end
                    REG_THRESHOLD:   cfg_threshold <= merge(cfg_threshold, reg_wdata, reg_wstrb);
                    REG_K: begin
                        cfg_k <= m_k[15:0];
                        bad_k <= gt_c(m_k[15:0], 16'd16383);
                    end
                    REG_MAX_CORNERS: cfg_max_corners <= merge(cfg_max_corners, reg_wdata, reg_wstrb);
                    default: ;  // read-only or unmapped: ignored
                endcase
            end
        end
    end

    assign irq = st_done && ctrl_irq_en;

    wire [31:0] status_word = ({31'd0, st_busy} << STATUS_BUSY_LSB)
                            | ({31'd0, st_done} << STATUS_DONE_LSB)
                            | ({31'd0, st_flags[0]} << STATUS_OVERFLOW_LSB)
                            | ({31'd0, st_flags[1]} << STATUS_SHORT_FRAME_LSB)
                            | ({31'd0, st_flags[2]} << STATUS_LONG_FRAME_LSB)
                            | ({31'd0, st_flags[3]} << STATUS_BAD_CONFIG_LSB)
                            | ({31'd0, st_flags[4]} << STATUS_ABORTED_LSB);
    wire [31:0] control_word = ({31'd0, ctrl_enable} << CONTROL_ENABLE_LSB)
                             | ({31'd0, ctrl_irq_en} << CONTROL_IRQ_EN_LSB);

    always @(*) begin
        case (reg_raddr & 12'hffc)
            REG_ID:          reg_rdata = HARRIS_ID_VALUE;
            REG_VERSION:     reg_rdata = HARRIS_VERSION_VALUE;
            REG_CAPS:        reg_rdata = CAPS_VALUE;
            REG_MAX_SIZE:    reg_rdata = MAX_SIZE_VALUE;
            REG_CONTROL:     reg_rdata = control_word;
            REG_STATUS:      reg_rdata = status_word;
            REG_WIDTH:       reg_rdata = {16'd0, cfg_width};
            REG_HEIGHT:      reg_rdata = {16'd0, cfg_height};
            REG_THRESHOLD:   reg_rdata = cfg_threshold;
            REG_K:           reg_rdata = {16'd0, cfg_k};
            REG_MAX_CORNERS: reg_rdata = cfg_max_corners;
            REG_FRAMES:      reg_rdata = cnt_frames;
            REG_CORNERS:     reg_rdata = cnt_corners;
            REG_DETECTED:    reg_rdata = cnt_detected;
            REG_CYCLES:      reg_rdata = cnt_cycles;
            REG_SIZE_ERRORS: reg_rdata = cnt_size_errors;
            default:         reg_rdata = 32'd0;
        endcase
    end
endmodule

`resetall
