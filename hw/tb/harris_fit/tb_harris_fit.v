`resetall
`timescale 1ns / 1ps
`default_nettype none

// tb_harris_fit: harris_fit (with harris_qdiv) against vectors from gen_cases.py: first
// one window at a time, then all of them as a stream of corners 3 enabled slots apart
// (sometimes 4 or 5), with random stalls (ce low) and random windows and corner flags in
// every slot whose window the fit must not use; the offsets are checked in every cycle
// they are valid (so too through stalls).
module tb_harris_fit;
    localparam integer LAT = 23;  // harris_fit's latency (FIT_LATENCY in harris_core.v)
    localparam integer NMAX = 1024;
    reg clk = 1'b0;
    always #5 clk = ~clk;
    reg  [287:0] win;
    wire signed [15:0] ox, oy;
    integer exp_x, exp_y, errs, n, mode, ncase;
    reg corner = 1'b0;
    reg rst = 1'b1;
    reg ce = 1'b1;
    // f(u, v) + f(0, 0), 33 bits signed: what harris_nms registers beside the window (win3s)
    wire [9*33-1:0] wsum;
    genvar gw;
    generate
        for (gw = 0; gw < 9; gw = gw + 1) begin : g_wsum
            assign wsum[gw*33 +: 33] = {win[gw*32+31], win[gw*32 +: 32]} + {win[4*32+31], win[4*32 +: 32]};
        end
    endgenerate
    harris_fit dut (.clk(clk), .rst(rst), .ce(ce), .win(win), .wsum(wsum), .corner(corner), .off_x(ox), .off_y(oy));

    reg [287:0] cw [0:NMAX-1];
    integer     cx [0:NMAX-1];
    integer     cy [0:NMAX-1];

    task fail(input integer id);
        begin
            errs = errs + 1;
            if (errs < 5) $display("mode %0d case %0d: got %0d %0d, want %0d %0d",
                                   mode, id, ox, oy, cx[id], cy[id]);
        end
    endtask

    // cases.vh calls check() once a window: mode 0 runs it, mode 1 stores it for the stream
    task check;
        begin
            cw[ncase] = win;
            cx[ncase] = exp_x;
            cy[ncase] = exp_y;
            if (mode == 0) begin
                corner = 1'b1;  // one slot: the next may not be a corner
                @(posedge clk);
                #1 corner = 1'b0;
                repeat (LAT - 1) @(posedge clk);
                #1;
                n = n + 1;
                if (ox !== exp_x[15:0] || oy !== exp_y[15:0]) fail(ncase);
            end
            ncase = ncase + 1;
        end
    endtask

    function [287:0] noise(input integer seed_unused);  // a random window
        integer b;
        begin
            for (b = 0; b < 9; b = b + 1) noise[b*32 +: 32] = $random;
        end
    endfunction

    // the stream: pend[i] = the case whose window entered i + 1 enabled slots ago (-1: none)
    integer pend [0:LAT-1];
    integer next, gap, p, seen;
    task stream;
        begin
            for (p = 0; p < LAT; p = p + 1) pend[p] = -1;
            next = 0;
            gap = 0;
            seen = 0;
            while (next < ncase || seen < ncase) begin
                ce = ($random & 3) != 0;              // 3 in 4 slots enabled
                if (ce && gap == 0 && next < ncase) begin
                    win = cw[next];
                    corner = 1'b1;
                end else begin
                    win = noise(0);
                    corner = !ce && ($random & 1);    // ignored while stalled
                end
                @(posedge clk);
                if (ce) begin
                    for (p = LAT - 1; p > 0; p = p - 1) pend[p] = pend[p-1];
                    if (corner) begin
                        pend[0] = next;
                        next = next + 1;
                        gap = (($random & 3) == 0) ? 3 + ($random & 1) : 2;  // 3 to 5 apart
                    end else begin
                        pend[0] = -1;
                        if (gap > 0) gap = gap - 1;
                    end
                end
                #1;
                if (pend[LAT-1] >= 0) begin
                    if (ce) begin
                        n = n + 1;
                        seen = seen + 1;
                    end
                    if (ox !== cx[pend[LAT-1]][15:0] || oy !== cy[pend[LAT-1]][15:0])
                        fail(pend[LAT-1]);
                end
            end
            ce = 1'b1;
        end
    endtask

    initial begin
        errs = 0;
        n = 0;
        win = 288'd0;
        @(posedge clk);
        #1 rst = 1'b0;
        repeat (11) @(posedge clk);  // no corner flags in the pipeline yet
        #1;
        mode = 0;
        ncase = 0;
`include "cases.vh"
        mode = 1;
        ncase = 0;
`include "cases.vh"
        stream;
        if (errs == 0) $display("tb_harris_fit: PASS (%0d checks)", n);
        else $display("tb_harris_fit: FAIL (%0d of %0d)", errs, n);
        $finish;
    end
endmodule

`resetall
