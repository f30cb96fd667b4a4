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
//   0x40 GRID     COLS, ROWS, PER_CELL (RW, latched per frame)
// Unmapped offsets read 0 and ignore writes; writes to read-only registers are ignored.
module harris_regs #(
    parameter [31:0] CAPS_VALUE     = 32'h18050507,  // CAPS as built
    parameter [31:0] MAX_SIZE_VALUE = 32'h08000800,  // MAX_SIZE as built
    parameter integer MIN_SIZE      = 16,            // smallest legal WIDTH, HEIGHT (harris_core's)
    parameter integer GRID          = 1              // 0: no grid built: GRID ignores writes, reads 0
) (
    input  wire        clk,
    input  wire        rst,
    // strobe interface
    input  wire        reg_wr,
    input  wire [11:0] reg_waddr,
    input  wire [31:0] reg_wdata,
    input  wire [3:0]  reg_wstrb,
    input  wire [11:0] reg_raddr,
    input  wire [31:0] reg_wword,       // the word written, one-hot below 0x80 (axil_slave's)
    input  wire        reg_raddr_low,
    output reg  [31:0] reg_rdata,       // the word at reg_raddr, registered (two cycles on)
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
    output reg  [4:0]  cfg_cols,        // GRID: 0, no grid
    output reg  [4:0]  cfg_rows,
    output reg  [3:0]  cfg_per_cell,
    output wire        cfg_bad,         // WIDTH, HEIGHT, K or GRID out of range (SPEC.md), registered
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
    wire [31:0] m_grid = merge({12'd0, cfg_per_cell, 3'd0, cfg_rows, 3'd0, cfg_cols}, reg_wdata, reg_wstrb);
    wire unused_m = &{1'b0, m_width[31:16], m_height[31:16], m_k[31:16], m_grid[31:20],
                      m_grid[15:13], m_grid[7:5]};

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
    reg bad_w, bad_h, bad_k, bad_g;
    assign cfg_bad = bad_w || bad_h || bad_k || (GRID != 0 && bad_g);
    // a grid asked for (COLS != 0) with a side above 16, no rows, or 0 or more than 8 a cell
    function bad_grid(input [4:0] cols, input [4:0] rows, input [3:0] per_cell);
        bad_grid = cols != 5'd0
            && (cols > 5'd16 || rows == 5'd0 || rows > 5'd16 || per_cell == 4'd0 || per_cell > 4'd8);
    endfunction
    // a register's read select: bits 6..2 of its offset, below 0x80 (every offset is: the
    // initial block checks the last, and the write's one-hot covers these), so that the
    // decode is one LUT level
    function [5:0] at(input [4:0] word);   // bits 6..2 of the offset
        at = {1'b1, word};
    endfunction
    wire [5:0] rsel = {reg_raddr_low, reg_raddr[6:2]};
    initial if (REG_GRID >= 12'h080) begin
        $error("harris_regs: an offset at or above 0x80 needs a wider select (instance %m)");
        $finish;
    end
    wire unused_addr = &{1'b0, reg_waddr, reg_raddr[11:7], reg_raddr[1:0]};
    // the write to each word (bits 6..2 of its offset): the one-hot select and reg_wr, one
    // LUT (a wire, not a function of module signals: a simulator re-evaluates a function in
    // a continuous assignment only when its arguments change)
    wire [31:0] wr_at = reg_wword & {32{reg_wr}};
    wire wr_control = wr_at[REG_CONTROL[6:2]] && reg_wstrb[0];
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
            cfg_cols        <= REG_GRID_RESET[4:0];
            cfg_rows        <= REG_GRID_RESET[12:8];
            cfg_per_cell    <= REG_GRID_RESET[19:16];
            bad_g           <= bad_grid(REG_GRID_RESET[4:0], REG_GRID_RESET[12:8], REG_GRID_RESET[19:16]);
        end else begin
            if (st_done_set) st_done <= 1'b1;
            // (read-only and unmapped words: ignored)
            if (wr_control) begin
                ctrl_enable    <= reg_wdata[CONTROL_ENABLE_LSB];
                ctrl_irq_en    <= reg_wdata[CONTROL_IRQ_EN_LSB];
                soft_reset     <= reg_wdata[CONTROL_SOFT_RESET_LSB];
                clear_counters <= reg_wdata[CONTROL_CLEAR_COUNTERS_LSB];
            end
            if (wr_at[REG_STATUS[6:2]] && reg_wstrb[0] && reg_wdata[STATUS_DONE_LSB] && !st_done_set)
                st_done <= 1'b0;
            if (wr_at[REG_WIDTH[6:2]]) begin
                cfg_width <= m_width[15:0];
                bad_w     <= bad_size(m_width[15:0], MAX_W);
            end
            if (wr_at[REG_HEIGHT[6:2]]) begin
                cfg_height <= m_height[15:0];
                bad_h      <= bad_size(m_height[15:0], MAX_H);
            end
            if (wr_at[REG_THRESHOLD[6:2]]) cfg_threshold <= merge(cfg_threshold, reg_wdata, reg_wstrb);
            if (wr_at[REG_K[6:2]]) begin
                cfg_k <= m_k[15:0];
                bad_k <= gt_c(m_k[15:0], 16'd16383);
            end
            if (wr_at[REG_MAX_CORNERS[6:2]]) cfg_max_corners <= merge(cfg_max_corners, reg_wdata, reg_wstrb);
            if (GRID != 0 && wr_at[REG_GRID[6:2]]) begin
                cfg_cols     <= m_grid[4:0];
                cfg_rows     <= m_grid[12:8];
                cfg_per_cell <= m_grid[19:16];
                bad_g        <= bad_grid(m_grid[4:0], m_grid[12:8], m_grid[19:16]);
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

    // The read: the select one-hot and registered (from the address, a register), then
    // the word an AND-OR of it, registered: two short levels (axil_slave samples it
    // two cycles after reg_rd)
    reg [16:0] rhot;
    always @(posedge clk) begin
        rhot[0] <= rsel == at(REG_ID[6:2]);
        rhot[1] <= rsel == at(REG_VERSION[6:2]);
        rhot[2] <= rsel == at(REG_CAPS[6:2]);
        rhot[3] <= rsel == at(REG_MAX_SIZE[6:2]);
        rhot[4] <= rsel == at(REG_CONTROL[6:2]);
        rhot[5] <= rsel == at(REG_STATUS[6:2]);
        rhot[6] <= rsel == at(REG_WIDTH[6:2]);
        rhot[7] <= rsel == at(REG_HEIGHT[6:2]);
        rhot[8] <= rsel == at(REG_THRESHOLD[6:2]);
        rhot[9] <= rsel == at(REG_K[6:2]);
        rhot[10] <= rsel == at(REG_MAX_CORNERS[6:2]);
        rhot[11] <= rsel == at(REG_FRAMES[6:2]);
        rhot[12] <= rsel == at(REG_CORNERS[6:2]);
        rhot[13] <= rsel == at(REG_DETECTED[6:2]);
        rhot[14] <= rsel == at(REG_CYCLES[6:2]);
        rhot[15] <= rsel == at(REG_SIZE_ERRORS[6:2]);
        rhot[16] <= rsel == at(REG_GRID[6:2]);
    end
    always @(posedge clk) begin
        reg_rdata <= ({32{rhot[0]}} & (HARRIS_ID_VALUE))
                   | ({32{rhot[1]}} & (HARRIS_VERSION_VALUE))
                   | ({32{rhot[2]}} & (CAPS_VALUE))
                   | ({32{rhot[3]}} & (MAX_SIZE_VALUE))
                   | ({32{rhot[4]}} & (control_word))
                   | ({32{rhot[5]}} & (status_word))
                   | ({32{rhot[6]}} & ({16'd0, cfg_width}))
                   | ({32{rhot[7]}} & ({16'd0, cfg_height}))
                   | ({32{rhot[8]}} & (cfg_threshold))
                   | ({32{rhot[9]}} & ({16'd0, cfg_k}))
                   | ({32{rhot[10]}} & (cfg_max_corners))
                   | ({32{rhot[11]}} & (cnt_frames))
                   | ({32{rhot[12]}} & (cnt_corners))
                   | ({32{rhot[13]}} & (cnt_detected))
                   | ({32{rhot[14]}} & (cnt_cycles))
                   | ({32{rhot[15]}} & (cnt_size_errors))
                   | ({32{rhot[16]}} & ({12'd0, cfg_per_cell, 3'd0, cfg_rows, 3'd0, cfg_cols}));
    end
endmodule

`resetall
