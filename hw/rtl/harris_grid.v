`resetall
`timescale 1ns / 1ps
`default_nettype none

// harris_grid: the per-cell selection of harris_core (SPEC.md §5b), between the record
// FIFO and the serializer (through a skid word; built with harris_core's GRID = 1). A
// frame with GRID.COLS = 0 passes through untouched (the word at the FIFO's head is the
// serializer's). With a grid,
// the frame's corner records are taken off the FIFO one at a time and kept, K a cell, in a
// slot memory that holds one band (a row of cells). Records come in raster order, so when a
// candidate of a later band is taken, or the end-of-frame record, the band held is final:
// its kept records go out cell by cell, slot by slot (MAX_CORNERS capping them), and each of
// its cells' threshold adapts for the next frame (7 cycles a cell) and its slots empty; then
// the next band, up to the candidate's (or the last band, then the end-of-frame record with
// the count of records sent and OVERFLOW).
//
// The gate: the NMS runs at ⌊THRESHOLD/64⌋ (no cell's threshold is lower) and a candidate
// counts for its cell when its score is above the cell's threshold. The test of a pixel's
// own score against a threshold does not depend on its neighbours, so gating after the
// fit is the model's gating in the NMS, and DETECTED is the candidates counted here.
//
// The unit is sequential (a candidate takes 13 cycles, 17 + K when it replaces a kept one
// and the cell's lowest is sought again; a band out 12 cycles a cell and at least 4 a
// record; the candidate that ended the band waits in w_r meanwhile); the FIFO absorbs bursts
// and fills only when candidates come faster for long, and then the core stalls as under
// output backpressure. Every carry chain starts at a register (the memories' words, the
// compares, the adaptation's steps are registered in turn).
// The frame controller starts no frame while the unit is busy, so the latched settings
// are the frame's whose records are at the head; records of earlier frames still in the
// FIFO when a grid frame starts pass through first (`lead`).
//
// Cells are addressed {row, column} (16 x 16 at most) in the thresholds, {column} in the
// band's state, slots {column, slot}: no multiply.
module harris_grid #(
    parameter integer XW = 11,      // bits of a column (MAX_WIDTH <= 2^XW)
    parameter integer YW = 11       // bits of a row
) (
    input  wire         clk,
    input  wire         rst,            // the core's registered reset

    // the frame controller
    // the frame's settings as the frame controller latched them (at frame_start; they
    // hold until the next frame, which waits while the unit is busy)
    input  wire         frame_start,    // a frame's settings are latched now
    input  wire [15:0]  g_w,
    input  wire [15:0]  g_h,
    input  wire [31:0]  g_thr,          // THRESHOLD
    input  wire [31:0]  g_maxc,         // MAX_CORNERS
    input  wire [4:0]   g_cols,
    input  wire [4:0]   g_rows,
    input  wire [3:0]   g_k,            // corners a cell
    input  wire         g_go,           // the frame runs with the grid
    input  wire         push_eof,       // an end-of-frame record enters the FIFO
    output reg          busy,           // a grid frame is not finished (no frame starts)

    // the record FIFO
    input  wire [128:0] head,
    input  wire         nonempty,
    output wire         pop,

    // the serializer, behind harris_core's skid word: a word offered is taken (out_pop)
    // when out_take, a register (the skid is empty), on consecutive cycles too
    output wire [128:0] out_head,
    output wire         out_nonempty,
    input  wire         out_pop,
    input  wire         out_take,

    // the counters of the frame just sent (harris_frame's, corrected)
    output reg          fix_set,
    output reg  [31:0]  fix_corners,
    output reg  [31:0]  fix_detected,
    output reg          fix_overflow
);
    localparam integer RW = XW + YW + 9 + 9 + 31;   // a kept record: x, y, dx, dy, score

    // ------------------------------------------------------------------ the frame's settings
    reg         gmode;                // a grid frame is in the unit; its records are at the head
    reg         reset_clear;          // the clear after reset is under way (S_CLEAR)
    reg  [5:0]  lead;                 // end-of-frame records of earlier frames still ahead
    reg  [5:0]  eofs;                 // end-of-frame records in the FIFO
    reg  [3:0]  g_cols_m1, g_rows_m1; // the last cell column, row (mod 16)
    reg         start_d;
    // the thresholds' key (what they were adapted for) and whether they start at THRESHOLD
    reg  [15:0] key_w, key_h;
    reg  [31:0] key_thr;
    reg  [4:0]  key_cols, key_rows;
    reg  [3:0]  key_k;
    reg         fresh;

    // the word taken off the FIFO (a register: the decisions on it are off the FIFO's
    // read path), and an end-of-frame record popped, one cycle on
    reg  [128:0] w_r;
    reg          eof_pop_r;

    // ------------------------------------------------------------------ memories
    reg  [RW-1:0] rec_mem [0:127];    // the band's: {column, slot}
    reg  [43:0]   meta_mem [0:15];    // {count[5:0], fill[3:0], min slot[2:0], min score[30:0]}
    reg  [31:0]   thr_mem [0:255];    // {row, column}
    reg           rec_we, meta_we, thr_we;
    reg  [6:0]    rec_wa, rec_ra;
    reg  [3:0]    meta_wa, meta_ra;
    reg  [7:0]    thr_wa, thr_ra;
    reg  [RW-1:0] rec_wd, rec_q;
    reg  [43:0]   meta_wd, meta_q;
    reg  [31:0]   thr_wd, thr_q;
    always @(posedge clk) begin
        if (rec_we) rec_mem[rec_wa] <= rec_wd;
        rec_q <= rec_mem[rec_ra];
    end
    always @(posedge clk) begin
        if (meta_we) meta_mem[meta_wa] <= meta_wd;
        meta_q <= meta_mem[meta_ra];
    end
    always @(posedge clk) begin
        if (thr_we) thr_mem[thr_wa] <= thr_wd;
        thr_q <= thr_mem[thr_ra];
    end

    // ------------------------------------------------------------------ cell geometry
    // cell width ⌈W/cols⌉ and height by restoring division at the frame's start: ready
    // long before the first corner
    reg  [16:0] cw, ch;               // quotients
    reg  [16:0] rem_x, rem_y;
    reg  [16:0] num_x, num_y;
    reg  [4:0]  div_i;
    localparam [2:0] G_IDLE = 3'd0, G_DIV = 3'd1, G_READY = 3'd2;
    reg  [2:0]  geo;
    reg  [3:0]  g_k2;                 // K + 2: the scan's last cycle

    // ------------------------------------------------------------------ the selection
    localparam [4:0] S_WAIT = 5'd0, S_CELL1 = 5'd1, S_CELL2 = 5'd2, S_READ = 5'd3,
                     S_DEC = 5'd4, S_SCAN = 5'd5, S_SCAN_END = 5'd6,
                     S_E_META = 5'd7, S_E_FILL = 5'd8, S_E_REC = 5'd9, S_E_DATA = 5'd10,
                     S_E_OUT = 5'd11, S_E_EOF = 5'd12, S_A_READ = 5'd13, S_A_WAIT = 5'd14,
                     S_A_WRITE = 5'd15, S_CLEAR = 5'd16, S_RWAIT = 5'd17, S_A_CALC = 5'd18,
                     S_LATCH = 5'd19, S_CMP = 5'd20, S_A_LATCH = 5'd21, S_A_PICK = 5'd22,
                     S_A_STEP = 5'd23,
                     S_TAKE = 5'd24,
                     S_E_CHK = 5'd25;
    reg  [4:0]  st;
    wire [XW-1:0] c_x     = w_r[XW-1:0];     // the candidate: the word taken
    wire [YW-1:0] c_y     = w_r[16 +: YW];
    wire [8:0]    c_dx    = w_r[40:32];
    wire [8:0]    c_dy    = w_r[56:48];
    wire [30:0]   c_score = w_r[94:64];
    // A candidate's cell, (x / cw, y / ch) as the model's (x < cols·cw <= 16·cw, so four
    // quotient bits): restoring division, a bit a cycle, the divisor shifted right a step
    reg  [20:0] dv_rx, dv_ry;         // the remainders
    reg  [20:0] dv_dx, dv_dy;         // cw << (3 - step), ch << (3 - step)
    reg  [3:0]  dv_qx, dv_qy;         // the quotients, most significant bit first
    reg  [1:0]  dv_n;                 // the step
    wire        dv_gex = dv_rx >= dv_dx;
    wire        dv_gey = dv_ry >= dv_dy;
    reg  [3:0]  cell_x, cell_y;
    reg  [31:0] detected, emitted;
    reg         overflow, aborted;
    reg  [3:0]  scan_i;               // slot read next
    reg  [2:0]  scan_n1, scan_n2, scan_n3;  // the slot read, 1, 2, 3 cycles on
    reg         scan_v1, scan_v2, scan_v3;
    reg  [30:0] scan_s3;              // rec_q's score, registered: the slot scan_n3's
    reg  [30:0] scan_min;
    reg  [2:0]  scan_slot;
    reg  [3:0]  e_fill, e_s;
    reg         e_done, cap_hit, last_x, last_y;
    reg  [4:0]  a_cell;               // the clear's cell; 16: done
    reg  [3:0]  band;                 // the band the slots hold (none before it is left)
    reg  [3:0]  cand_x, cand_y;       // the candidate's cell while the bands before go out
    reg         e_eof;                // the bands go out for the end-of-frame record
    reg         next_cand;            // the band after the one going out is the candidate's
    reg         keys_now;             // the frame is done: its settings are the thresholds' key

    // the memories' outputs are registered before any carry chain sees them (meta_r,
    // t_r: S_LATCH, S_A_LATCH), and the compares registered before the decision (S_CMP)
    reg  [43:0] meta_r;
    reg  [31:0] t_r;
    reg         pass, below_min, above_min, has_room;
    wire [3:0]  m_fill  = meta_r[37:34];
    wire [5:0]  m_count = meta_r[43:38];
    wire [2:0]  m_slot  = meta_r[33:31];
    wire [30:0] m_min   = meta_r[30:0];
    wire [3:0]  q_fill  = meta_q[37:34];   // the emission's, straight from the memory
    wire [31:0] t_eff   = fresh ? g_thr : thr_q;
    wire [5:0]  count1  = (m_count == 6'd63) ? m_count : m_count + 6'd1;
    wire [7:0]  cell_a    = {cell_y, cell_x};
    wire [RW-1:0] c_rec = {c_x, c_y, c_dx, c_dy, c_score};

    // adaptation (after the frame): t' from the cell's threshold and its candidates
    wire [31:0] a_floor = {6'd0, g_thr[31:6]};
    wire [33:0] a_ceil4 = {g_thr, 2'b00};
    wire [31:0] a_ceil  = (a_ceil4[33:32] != 2'd0) ? 32'hFFFF_FFFF : a_ceil4[31:0];
    // in two steps (S_A_CALC, S_A_WRITE): one carry chain each
    wire [31:0] a_low   = t_r - {2'd0, t_r[31:2]};
    reg  [31:0] a_step_r;
    wire [32:0] a_sum   = {1'b0, t_r} + {1'b0, a_step_r};
    wire [7:0]  k8      = {4'd0, g_k};
    wire [7:0]  n8      = {2'd0, m_count};
    reg  [31:0] a_low_r, a_up_r, a_keep_r, a_floor_r, a_ceil_r;
    reg         a_lower, a_raise, a_low_ok, a_up_ok;
    wire [31:0] a_new   = a_lower ? (a_low_ok ? a_low_r : a_floor_r)
                        : a_raise ? (a_up_ok ? a_up_r : a_ceil_r)
                        : a_keep_r;

    // the words the serializer sees
    wire [127:0] kept_rec = {8'hC1, 24'd0, 1'b0, rec_q[30:0],
                             {7{rec_q[39]}}, rec_q[39:31], {7{rec_q[48]}}, rec_q[48:40],
                             {(16-YW){1'b0}}, rec_q[RW-XW-1 -: YW], {(16-XW){1'b0}}, rec_q[RW-1 -: XW]};
    wire [127:0] eof_rec  = {w_r[127:97], w_r[96] || overflow, w_r[95:64], emitted, w_r[31:0]};
    reg  lead_zero;                   // lead == 0, a register beside it
    // Who has the FIFO: the unit (act_r: a grid frame's records are at the head) or the
    // serializer (byp_ok: passing through). A bypass pop waits two cycles after an
    // end-of-frame record (hold), so that act_r, a cycle behind lead_zero and two behind
    // the pop, is set before the serializer could take a grid frame's first word.
    reg  act_r, byp_ok;
    assign out_head     = !act_r ? head
                        : (st == S_E_EOF) ? {1'b1, eof_rec} : {1'b0, kept_rec};
    // a word taken is seen a cycle on (popped_r, a register: the states are off the
    // serializer's path), so no word is offered in the cycle after a take
    reg    popped_r;
    wire   grid_ne      = (st == S_E_OUT || st == S_E_EOF) && !popped_r;
    assign out_nonempty = (byp_ok && nonempty) || (act_r && grid_ne);
    // S_WAIT and ready for a word, a register (a cycle late, and cleared by the take)
    reg    wait_ready;
    wire   take         = wait_ready && nonempty;
    // (the FIFO's pop from registers only: the skid's room in bypass)
    assign pop          = nonempty && (wait_ready || (byp_ok && out_take));

    // (a grid frame's start sets busy two cycles after frame_start, and a frame may start
    // a cycle after it falls: neither loses a frame, the frame controller is running then)

    // Registers loaded every cycle from values that hold while the states that read them
    // run (no enable, so no state decode on their pins): the memories' words (meta_r, t_r:
    // S_LATCH's, S_A_LATCH's), the compares, the adaptation's steps, a slot's write.
    always @(posedge clk) begin
        meta_r    <= meta_q;
        t_r       <= t_eff;
        pass      <= {1'b0, c_score} > t_r;
        below_min <= c_score < m_min;
        above_min <= c_score > m_min;
        has_room  <= m_fill < g_k;
        a_step_r  <= {3'd0, t_r[31:3]} | {31'd0, t_r[31:3] == 29'd0};   // max(t/8, 1)
        a_low_r   <= a_low;
        a_up_r    <= a_sum[32] ? 32'hFFFF_FFFF : a_sum[31:0];
        a_keep_r  <= t_r;
        a_lower   <= n8 < k8;
        a_raise   <= n8 > {k8[5:0], 2'b00};
        a_floor_r <= a_floor;
        a_ceil_r  <= a_ceil;
        a_low_ok  <= a_low_r > a_floor_r;
        a_up_ok   <= a_up_r < a_ceil_r;
        rec_wd    <= c_rec;
        rec_wa    <= {cell_x, has_room ? m_fill[2:0] : m_slot};
        e_done    <= e_s >= e_fill;
        cap_hit   <= emitted == g_maxc;
        last_x    <= cell_x == g_cols_m1;
        last_y    <= cell_y == g_rows_m1;
        next_cand <= cell_y + 4'd1 == cand_y;
        thr_wd    <= a_new;
        // the clear writes a_cell's, the rest the cell's (the candidate's, the adapted one)
        meta_wa   <= (st == S_CLEAR) ? a_cell[3:0] : cell_x;
        thr_wa    <= cell_a;
        // the memory's word: S_DEC's (a slot filled, or only the count), S_SCAN_END's
        // (the lowest sought again), zero for the adaptation and the clear
        meta_wd   <= (st == S_DEC && has_room)
                     ? ((m_fill == 4'd0 || below_min) ? {count1, m_fill + 4'd1, m_fill[2:0], c_score}
                                                       : {count1, m_fill + 4'd1, m_slot, m_min})
                   : (st == S_DEC) ? {count1, meta_r[37:0]}
                   : (st == S_SCAN_END) ? {count1, m_fill, scan_slot, scan_min}
                   : 44'd0;
    end

    // The scan's pipeline, loaded every cycle (no state decode on enables): outside S_SCAN
    // it empties, so S_SCAN starts with slot 0 and nothing in flight
    wire in_scan = st == S_SCAN;
    always @(posedge clk) begin
        scan_i  <= in_scan ? scan_i + 4'd1 : 4'd0;
        scan_v1 <= in_scan && scan_i < g_k;
        scan_n1 <= scan_i[2:0];
        scan_v2 <= in_scan && scan_v1;
        scan_n2 <= scan_n1;
        scan_v3 <= in_scan && scan_v2;
        scan_n3 <= scan_n2;
        scan_s3 <= rec_q[30:0];
    end

    // The division: loaded from the word taken in S_TAKE, a step every cycle after (no
    // enable: only S_CELL1's four steps are read, in S_CELL2)
    always @(posedge clk) begin
        if (st == S_TAKE) begin
            dv_rx <= {{(21-XW){1'b0}}, c_x};
            dv_ry <= {{(21-YW){1'b0}}, c_y};
            dv_dx <= {1'b0, cw, 3'd0};
            dv_dy <= {1'b0, ch, 3'd0};
            dv_n  <= 2'd0;
        end else begin
            dv_rx <= dv_gex ? dv_rx - dv_dx : dv_rx;
            dv_ry <= dv_gey ? dv_ry - dv_dy : dv_ry;
            dv_dx <= {1'b0, dv_dx[20:1]};
            dv_dy <= {1'b0, dv_dy[20:1]};
            dv_n  <= dv_n + 2'd1;
        end
        dv_qx <= {dv_qx[2:0], dv_gex};
        dv_qy <= {dv_qy[2:0], dv_gey};
    end

    always @(posedge clk) begin
        rec_we  <= 1'b0;
        meta_we <= 1'b0;
        thr_we  <= 1'b0;
        fix_set <= 1'b0;
        keys_now <= 1'b0;
        // (a register's pulse: the key's 78 enables are off the state decode; the unit is
        // busy until the cycle it lands, so no frame starts before)
        if (keys_now) begin
            fresh    <= 1'b0;
            key_w    <= g_w;
            key_h    <= g_h;
            key_thr  <= g_thr;
            key_cols <= g_cols;
            key_rows <= g_rows;
            key_k    <= g_k;
        end
        // (end-of-frame records popped are counted a cycle late: a bypass pop waits for it)
        eof_pop_r  <= pop && head[128];
        popped_r   <= out_pop && act_r && (st == S_E_OUT || st == S_E_EOF);
        wait_ready <= st == S_WAIT && busy && act_r && geo == G_READY && !take && !rst;
        act_r      <= gmode && lead_zero && !rst;
        byp_ok     <= !(gmode && lead_zero) && !(pop && head[128]) && !eof_pop_r || rst;
        eofs <= eofs + {5'd0, push_eof} - {5'd0, eof_pop_r};
        if (gmode && !lead_zero && eof_pop_r) begin
            lead      <= lead - 6'd1;
            lead_zero <= lead == 6'd1;
        end
        // the frame's settings, then (start_d, the next cycle) the grid frame's start
        start_d <= frame_start;
        if (start_d) begin
            if (g_go) begin
                busy      <= 1'b1;
                gmode     <= 1'b1;
                lead      <= eofs - {5'd0, eof_pop_r};
                lead_zero <= eofs == {5'd0, eof_pop_r};
                geo       <= G_DIV;
                if (st != S_CLEAR) st <= S_WAIT;   // (the clear after reset goes on)
                detected  <= 32'd0;
                emitted   <= 32'd0;
                overflow  <= 1'b0;
                band      <= 4'd0;
                num_x     <= {1'b0, g_w} + {12'd0, g_cols} - 17'd1;
                num_y     <= {1'b0, g_h} + {12'd0, g_rows} - 17'd1;
                g_cols_m1 <= g_cols[3:0] - 4'd1;
                g_rows_m1 <= g_rows[3:0] - 4'd1;
                g_k2      <= g_k + 4'd2;
                if (g_w != key_w || g_h != key_h || g_thr != key_thr
                    || g_cols != key_cols || g_rows != key_rows || g_k != key_k)
                    fresh <= 1'b1;
            end else begin
                gmode <= 1'b0;
            end
        end

        // geometry: 17 division steps, then 15 edges
        case (geo)
            G_DIV: begin
                rem_x <= ({rem_x[15:0], num_x[16]} >= {12'd0, g_cols})
                       ? {rem_x[15:0], num_x[16]} - {12'd0, g_cols} : {rem_x[15:0], num_x[16]};
                cw    <= {cw[15:0], {rem_x[15:0], num_x[16]} >= {12'd0, g_cols}};
                num_x <= {num_x[15:0], 1'b0};
                rem_y <= ({rem_y[15:0], num_y[16]} >= {12'd0, g_rows})
                       ? {rem_y[15:0], num_y[16]} - {12'd0, g_rows} : {rem_y[15:0], num_y[16]};
                ch    <= {ch[15:0], {rem_y[15:0], num_y[16]} >= {12'd0, g_rows}};
                num_y <= {num_y[15:0], 1'b0};
                div_i <= div_i + 5'd1;
                if (div_i == 5'd16) geo <= G_READY;
            end
            default: begin
                // idle or ready: the division starts from zero (no frame starts while it
                // runs, so these hold from the last frame's end on; cw and ch need none:
                // the division shifts all 17 bits in)
                rem_x <= 17'd0;
                rem_y <= 17'd0;
                div_i <= 5'd0;
            end
        endcase

        case (st)
            S_WAIT: begin
                w_r <= head;
                if (take) st <= S_TAKE;
            end
            S_TAKE: begin
                if (w_r[128]) begin
                    // the bands from the one held to the last go out (an aborted
                    // frame's: none more), then the end-of-frame record
                    aborted <= w_r[100];   // status bit 4: ABORTED
                    cell_x  <= 4'd0;
                    cell_y  <= band;
                    e_eof   <= 1'b1;
                    st      <= w_r[100] ? S_E_EOF : S_E_META;
                end else begin
                    st      <= S_CELL1;
                end
            end
            S_CELL1: if (dv_n == 2'd3) st <= S_CELL2;   // the division's four steps
            S_CELL2: begin
                // a candidate of a later band: the bands before it go out first (the
                // records come in raster order, so none of theirs is to come)
                cand_x  <= dv_qx;
                cand_y  <= dv_qy;
                e_eof   <= 1'b0;
                if (dv_qy > band) begin
                    cell_x <= 4'd0;
                    cell_y <= band;
                    st     <= S_E_META;
                end else begin
                    cell_x <= dv_qx;
                    cell_y <= dv_qy;
                    st     <= S_READ;
                end
            end
            S_READ: begin
                meta_ra <= cell_x;
                thr_ra  <= cell_a;
                st      <= S_RWAIT;
            end
            S_RWAIT: st <= S_LATCH;   // the memories read meta_ra
            S_LATCH: begin            // meta_q, thr_q hold the cell's
                st     <= S_CMP;
            end
            S_CMP: begin
                st        <= S_DEC;
            end
            S_DEC: begin
                st <= S_WAIT;
                if (pass) begin
                    detected <= detected + 32'd1;
                    if (has_room) begin
                        rec_we  <= 1'b1;
                        meta_we <= 1'b1;
                    end else if (above_min) begin
                        rec_we    <= 1'b1;
                        st        <= S_SCAN;   // (the scan's pipeline is empty now)
                    end else begin
                        meta_we <= 1'b1;
                    end
                end
            end
            S_SCAN: begin
                // slot scan_i is read (the replaced one was written in the first
                // cycle, before any read); rec_q holds slot scan_n2 when scan_v2,
                // scan_s3 slot scan_n3. The lowest score, the first slot among equals.
                rec_ra  <= {cell_x, scan_i[2:0]};
                if (scan_v3 && (scan_n3 == 3'd0 || scan_s3 < scan_min)) begin
                    scan_min  <= scan_s3;
                    scan_slot <= scan_n3;
                end
                if (scan_i == g_k2) st <= S_SCAN_END;
            end
            S_SCAN_END: begin
                meta_we <= 1'b1;
                st      <= S_WAIT;
            end

            // ---------------------------------------------------------- out
            S_E_META: begin
                meta_ra <= cell_x;
                st      <= S_E_FILL;
            end
            S_E_FILL: st <= S_E_REC;   // meta_q is the cell's next cycle
            S_E_REC: begin
                e_fill <= q_fill;
                e_s    <= 4'd0;
                rec_ra <= {cell_x, 3'd0};
                st     <= S_E_CHK;
            end
            S_E_CHK: st <= S_E_DATA;   // e_done, cap_hit are e_s's, emitted's next cycle
            S_E_DATA: begin
                // the cell's records are out, or the cap drops the rest: it adapts
                if (e_done) begin
                    st <= S_A_READ;
                end else if (cap_hit) begin
                    overflow <= 1'b1;
                    st       <= S_A_READ;
                end else begin
                    st <= S_E_OUT;
                end
            end
            S_E_OUT: if (popped_r) begin
                emitted <= emitted + 32'd1;
                e_s     <= e_s + 4'd1;
                rec_ra  <= {cell_x, e_s[2:0] + 3'd1};
                st      <= S_E_CHK;
            end
            S_E_EOF: if (popped_r) begin
                fix_set      <= 1'b1;
                fix_corners  <= emitted;
                fix_detected <= detected;
                fix_overflow <= overflow || w_r[96];
                // every cell adapted and its slots emptied (an aborted frame's are
                // cleared, and the thresholds start again; a reset stores no key)
                a_cell       <= aborted ? 5'd0 : 5'd16;
                keys_now     <= !(aborted || rst);
                st           <= S_CLEAR;
                if (aborted) fresh <= 1'b1;
            end

            // ---------------------------------------------------------- adapt
            S_A_READ: begin
                meta_ra <= cell_x;
                thr_ra  <= cell_a;
                st      <= S_A_WAIT;
            end
            S_A_WAIT: st <= S_A_LATCH;
            S_A_LATCH: begin
                st     <= S_A_STEP;
            end
            S_A_STEP: begin
                st       <= S_A_CALC;
            end
            S_A_CALC: begin
                st       <= S_A_PICK;
            end
            S_A_PICK: begin
                st       <= S_A_WRITE;
            end
            S_A_WRITE: begin
                // the threshold for the next frame, the cell's slots emptied; then the
                // band's next cell, or the next band, or the candidate that was waiting
                thr_we  <= 1'b1;
                meta_we <= 1'b1;
                if (!last_x) begin
                    cell_x <= cell_x + 4'd1;
                    st     <= S_E_META;
                end else begin
                    band   <= cell_y + 4'd1;
                    cell_x <= 4'd0;
                    if (e_eof) begin
                        cell_y <= cell_y + 4'd1;
                        st     <= last_y ? S_E_EOF : S_E_META;
                    end else if (next_cand) begin
                        cell_x <= cand_x;
                        cell_y <= cand_y;
                        st     <= S_READ;
                    end else begin
                        cell_y <= cell_y + 4'd1;
                        st     <= S_E_META;
                    end
                end
            end
            S_CLEAR: begin
                // every column's state to zero (after reset, an aborted frame); done at 16
                if (!a_cell[4]) begin
                    meta_we <= 1'b1;
                    a_cell  <= a_cell + 5'd1;
                end else if (reset_clear) begin
                    // frames pass meanwhile; a grid frame that started waits for it
                    reset_clear <= 1'b0;
                    st          <= S_WAIT;
                end else begin
                    busy  <= 1'b0;
                    gmode <= 1'b0;
                    st    <= S_WAIT;
                end
            end
            default: st <= S_WAIT;
        endcase
        // the reset last: it wins over the body, and the data registers are off its net
        if (rst) begin
            busy  <= 1'b0;
            gmode <= 1'b0;
            reset_clear <= 1'b1;  // the slots' state is cleared after reset
            lead  <= 6'd0;
            lead_zero <= 1'b1;
            eofs  <= 6'd0;
            eof_pop_r <= 1'b0;
            popped_r  <= 1'b0;
            geo   <= G_IDLE;
            st    <= S_CLEAR;
            a_cell <= 5'd0;
            fresh <= 1'b1;
            aborted <= 1'b0;
            key_w  <= 16'd0;
            key_h  <= 16'd0;
            key_thr  <= 32'd0;
            key_cols <= 5'd0;
            key_rows <= 5'd0;
            key_k    <= 4'd0;
        end
    end
    wire unused = &{1'b0, rem_x[16], rem_y[16], w_r[127:101], w_r[99:97],
                    w_r[63:57], w_r[47:41], w_r[31:16+YW], w_r[15:XW], w_r[95]};
endmodule

`resetall
