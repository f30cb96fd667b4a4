`resetall
`timescale 1ns / 1ps
`default_nettype none

// cosim_forstner: forstner_sums against harrier_sim::locator::sums_at, the model's own
// window sums. The vectors (vectors.vh: W, SLOTS, WINDOWS, FRAMES; pix.hex, a stream of
// frames of width W stacked; expect.hex, the five sums of every slot that centres an
// interior window of its frame, with bit 167 set; 0 elsewhere) are written by `cargo run -p harrier-sim
// --example forstner_vectors` (hw/study/tb/forstner/run.sh; Verilator or Icarus). ce is low on about a fifth of
// the cycles, with garbage on the pixel input meanwhile. Each output is matched to its
// window through the tag (the newest pixel's slot) when out_valid is high; every sum of every interior window is
// compared exactly, and the bench fails unless all WINDOWS were.
module cosim_forstner;
`include "vectors.vh"
    reg clk = 1'b0;
    always #5 clk = ~clk;
    reg  [7:0]  pix = 8'd0;
    reg  [6:0]  col = 7'd0;
    reg         ce = 1'b0;
    reg  [20:0] tag = 21'd0;   // {valid, slot}
    wire [20:0] tag_out;
    wire        ov;
    wire [31:0] a, c;
    wire signed [32:0] b;
    wire signed [34:0] r1, r2;
    reg  [7:0]   pixm [0:SLOTS-1];
    reg  [167:0] want [0:SLOTS-1];
    reg  [167:0] got;
    integer e = 0, i, n, errs = 0, checked = 0, valid = 0, flushed = 0;
    reg [31:0] lfsr = 32'h1357_9bdf;

    forstner_sums #(.MAX_WIDTH(128), .AW(7), .TAGW(21)) dut (
        .clk(clk), .ce(ce), .pix(pix), .col(col), .tag_in(tag), .tag_out(tag_out), .out_valid(ov),
        .a(a), .b(b), .c(c), .r1(r1), .r2(r2));

    initial begin
        $readmemh("pix.hex", pixm);
        $readmemh("expect.hex", want);
        for (i = 0; i < SLOTS; i = i + 1) if (want[i][167]) valid = valid + 1;
        @(negedge clk);
        pix = pixm[0];
        tag = {1'b1, 20'd0};
        ce = 1'b1;
        while (flushed < 64) begin
            @(posedge clk);
            if (ce) e = e + 1;
            #1;
            if (ov && tag_out[20] === 1'b1) begin
                n = tag_out[19:0] - 5 * W - 5;  // the window's centre
                if (n >= 0 && want[n][167]) begin
                    got = {1'b1, r2, r1, c, b, a};
                    if (got !== want[n]) begin
                        errs = errs + 1;
                        if (errs <= 8)
                            $display("slot %0d (x %0d, row %0d): a %0d b %0d c %0d r1 %0d r2 %0d, model %h",
                                     n, n % W, n / W, a, b, c, r1, r2, want[n]);
                    end
                    checked = checked + 1;
                end
                if (errs >= 100) flushed = 64;  // a broken design: stop early
            end
            if (ce && e >= SLOTS) flushed = flushed + 1;
            lfsr = {lfsr[30:0], lfsr[31] ^ lfsr[21] ^ lfsr[1] ^ lfsr[0]};
            ce = (lfsr[2:0] != 3'd0 && lfsr[4:3] != 2'd0) ? 1'b1 : 1'b0;
            // garbage while ce is low; zeros without a valid tag after the stream
            pix = !ce ? lfsr[15:8] : (e < SLOTS) ? pixm[e] : 8'd0;
            tag = (e < SLOTS) ? {1'b1, e[19:0]} : 21'd0;
            col = e % W;
        end
        if (errs == 0 && checked == valid && valid == WINDOWS && valid > 0)
            $display("cosim_forstner: PASS (%0d frames, %0d windows x 5 sums, %0d slots)", FRAMES, checked, SLOTS);
        else
            $display("cosim_forstner: FAIL (%0d mismatches, %0d of %0d windows checked)", errs, checked, valid);
        $finish;
    end
endmodule

`resetall
