`resetall
`timescale 1ns / 1ps
`default_nettype none

// cosim_lowrank: conv_factored with RANK > 1, constant taps and the same taps loaded
// through the coefficient port, against harrier_sim::kernel's model on a kernel that is
// not separable. The vectors (kernel.vh: N, RANK, TW, W, SLOTS, U, V; pix.hex;
// expect.hex, x where the window is not yet inside the stream) are written by
// `cargo run -p harrier-sim --example conv_vectors` (hw/study/tb/lowrank/run.sh). ce is low on
// about a fifth of the cycles. Exact comparison; every slot with a model value is checked.
module cosim_lowrank;
`include "kernel.vh"
    reg clk = 1'b0;
    always #5 clk = ~clk;
    reg  [7:0]  pix = 8'd0;
    reg  [6:0]  col = 7'd0;
    reg         ce = 1'b0;
    reg         we = 1'b0;
    reg  [9:0]  addr = 10'd0;
    reg  [TW-1:0] data = {TW{1'b0}};
    reg  [7:0]  pixm [0:SLOTS-1];
    reg  [47:0] want [0:SLOTS-1];
    wire signed [47:0] oc, op;
    integer e = 0, i, errs = 0, checked = 0, valid = 0, last = -1;
    reg [31:0] lfsr = 32'h0bad_cafe;

    function integer clog2(input integer v);
        integer q;
        begin
            clog2 = 0;
            for (q = v - 1; q > 0; q = q / 2) clog2 = clog2 + 1;
        end
    endfunction
    localparam integer LAT = 5 + 2 * clog2(N) + clog2(RANK);

    conv_factored #(.N(N), .RANK(RANK), .TW(TW), .PROG(0), .U(U), .V(V), .MAX_WIDTH(128), .AW(7))
        fc (.clk(clk), .ce(ce), .pix(pix), .col(col), .coef_we(1'b0), .coef_addr(10'd0),
            .coef_data({TW{1'b0}}), .out(oc));
    conv_factored #(.N(N), .RANK(RANK), .TW(TW), .PROG(1), .MAX_WIDTH(128), .AW(7))
        fp (.clk(clk), .ce(ce), .pix(pix), .col(col), .coef_we(we), .coef_addr(addr),
            .coef_data(data), .out(op));

    initial begin
        $readmemh("pix.hex", pixm);
        $readmemh("expect.hex", want);
        for (i = 0; i < SLOTS; i = i + 1) if (want[i] !== 48'bx) valid = valid + 1;
        // the programmable instance gets the same taps through its port
        @(negedge clk);
        we = 1'b1;
        for (i = 0; i < RANK * N; i = i + 1) begin
            addr = i; data = U[i*TW +: TW]; @(negedge clk);
            addr = RANK * N + i; data = V[i*TW +: TW]; @(negedge clk);
        end
        we = 1'b0;
        pix = pixm[0];
        ce = 1'b1;
        while (e < SLOTS + LAT) begin
            @(posedge clk);
            if (ce) e = e + 1;
            #1;
            if (e - LAT >= 0 && e - LAT < SLOTS && want[e - LAT] !== 48'bx) begin
                if (oc !== want[e - LAT] || op !== want[e - LAT]) begin
                    errs = errs + 1;
                    if (errs < 8) $display("slot %0d: constant %0d, programmable %0d, model %0d",
                                           e - LAT, oc, op, $signed(want[e - LAT]));
                end
                if (e - LAT != last) checked = checked + 1;
                last = e - LAT;
            end
            lfsr = {lfsr[30:0], lfsr[31] ^ lfsr[21] ^ lfsr[1] ^ lfsr[0]};
            ce = (lfsr[2:0] != 3'd0 && lfsr[4:3] != 2'd0) ? 1'b1 : 1'b0;
            pix = (e < SLOTS) ? pixm[e] : 8'd0;
            col = e % W;
        end
        if (errs == 0 && checked == valid && valid > 0)
            $display("cosim_lowrank: PASS (%0dx%0d, rank %0d: %0d slots, constant and programmable)", N, N, RANK, checked);
        else
            $display("cosim_lowrank: FAIL (%0d mismatches, %0d of %0d slots checked)", errs, checked, valid);
        $finish;
    end
endmodule

`resetall
