`resetall
`timescale 1ns / 1ps
`default_nettype none

// and_tree: the AND of COUNT bits as a registered tree of FANIN-input ANDs (one LUT6 a
// node at FANIN = 6), one register per level: latency ceil(log_FANIN(COUNT)) enabled
// cycles, 0 for a single bit. Reduces nms_naive's registered comparison results.
module and_tree #(
    parameter integer COUNT = 8,  // bits, >= 1
    parameter integer FANIN = 6   // inputs of a node, 2 ..= 6
) (
    input  wire             clk,
    input  wire             ce,
    input  wire [COUNT-1:0] in,
    output wire             out
);
    function integer levels(input integer v);
        integer t;
        begin
            levels = 0;
            for (t = v; t > 1; t = (t + FANIN - 1) / FANIN) levels = levels + 1;
        end
    endfunction
    function integer bits(input integer l);  // bits at level l
        integer t, k;
        begin
            t = COUNT;
            for (k = 0; k < l; k = k + 1) t = (t + FANIN - 1) / FANIN;
            bits = t;
        end
    endfunction
    localparam integer LEVELS = levels(COUNT);

    initial begin
        if (COUNT < 1 || FANIN < 2 || FANIN > 6) begin
            $error("and_tree: need COUNT >= 1 and FANIN in 2..6 (instance %m)");
            $finish;
        end
    end

    genvar l, i;
    generate
        for (l = 0; l <= LEVELS; l = l + 1) begin : g_lv
            wire [bits(l)-1:0] v;
            if (l == 0) begin : g_in
                assign v = in;
            end else begin : g_and
                for (i = 0; i < bits(l); i = i + 1) begin : g_node
                    // inputs i*FANIN .. of the level below (fewer in the last node)
                    localparam integer LO = i * FANIN;
                    localparam integer K  = (bits(l - 1) - LO < FANIN) ? bits(l - 1) - LO : FANIN;
                    reg a;
                    always @(posedge clk) begin
                        if (ce) a <= &g_lv[l-1].v[LO +: K];
                    end
                    assign v[i] = a;
                end
            end
        end
    endgenerate
    assign out = g_lv[LEVELS].v[0];
    generate
        if (LEVELS == 0) begin : g_wire
            wire unused_clk = &{1'b0, clk, ce};
        end
    endgenerate
endmodule

`resetall
