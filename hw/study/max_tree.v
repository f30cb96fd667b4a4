`resetall
`timescale 1ns / 1ps
`default_nettype none

// max_tree: the maximum of COUNT signed words as a registered binary tree of
// compare-selects, one register per level (latency $clog2(COUNT) enabled cycles, 0 for a
// single word), so no path holds more than one compare-select. Used by the NMS reference
// designs (nms_factored, nms_slide); add_tree's counterpart.
module max_tree #(
    parameter integer COUNT = 4,   // words, >= 1
    parameter integer W     = 32   // bits per word (signed)
) (
    input  wire                clk,
    input  wire                ce,
    input  wire [COUNT*W-1:0]  in,
    output wire signed [W-1:0] out
);
    function integer clog2(input integer v);
        integer t;
        begin
            clog2 = 0;
            for (t = v - 1; t > 0; t = t / 2) clog2 = clog2 + 1;
        end
    endfunction
    function integer words(input integer l);  // words at level l: ceil(COUNT / 2^l)
        words = (COUNT + (1 << l) - 1) >> l;
    endfunction
    localparam integer LEVELS = clog2(COUNT);

    initial begin
        if (COUNT < 1 || W < 1) begin
            $error("max_tree: need COUNT >= 1 and W >= 1 (instance %m)");
            $finish;
        end
    end

    genvar l, i;
    generate
        for (l = 0; l <= LEVELS; l = l + 1) begin : g_lv
            wire [words(l)*W-1:0] v;
            if (l == 0) begin : g_in
                assign v = in;
            end else begin : g_cs
                for (i = 0; i < words(l); i = i + 1) begin : g_node
                    reg signed [W-1:0] m;
                    if (2 * i + 1 < words(l - 1)) begin : g_pair
                        wire signed [W-1:0] a = g_lv[l-1].v[(2*i)*W +: W];
                        wire signed [W-1:0] b = g_lv[l-1].v[(2*i+1)*W +: W];
                        always @(posedge clk) begin
                            if (ce) m <= (a > b) ? a : b;
                        end
                    end else begin : g_pass
                        always @(posedge clk) begin
                            if (ce) m <= $signed(g_lv[l-1].v[(2*i)*W +: W]);
                        end
                    end
                    assign v[i*W +: W] = m;
                end
            end
        end
    endgenerate
    assign out = $signed(g_lv[LEVELS].v[0 +: W]);
    generate
        if (LEVELS == 0) begin : g_wire
            wire unused_clk = &{1'b0, clk, ce};
        end
    endgenerate
endmodule

`resetall
