`resetall
`timescale 1ns / 1ps
`default_nettype none

// tb_harris_fit: harris_fit (with harris_qdiv) against vectors from gen_cases.py, one
// window at a time.
module tb_harris_fit;
    reg clk = 1'b0;
    always #5 clk = ~clk;
    reg  [287:0] win;
    wire signed [15:0] ox, oy;
    integer exp_x, exp_y, errs, n;
    reg corner = 1'b0;
    reg rst = 1'b1;
    harris_fit dut (.clk(clk), .rst(rst), .ce(1'b1), .win(win), .corner(corner), .off_x(ox), .off_y(oy));

    task check;
        begin
            corner = 1'b1;  // one slot: the next may not be a corner
            @(posedge clk);
            #1 corner = 1'b0;
            repeat (22) @(posedge clk);  // harris_fit's latency, 23
            #1;
            n = n + 1;
            if (ox !== exp_x[15:0] || oy !== exp_y[15:0]) begin
                errs = errs + 1;
                if (errs < 5) $display("case %0d: got %0d %0d, want %0d %0d", n, ox, oy, exp_x, exp_y);
            end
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
`include "cases.vh"
        if (errs == 0) $display("tb_harris_fit: PASS (%0d cases)", n);
        else $display("tb_harris_fit: FAIL (%0d of %0d)", errs, n);
        $finish;
    end
endmodule

`resetall
