`resetall
`timescale 1ns / 1ps
`default_nettype none

// add_tree: the sum of COUNT signed words as a registered binary tree, one register per
// level (latency $clog2(COUNT) enabled cycles, 0 for a single word), so no path holds
// more than one adder. Used by the area-comparison designs (conv_factored, conv_naive).
module add_tree #(
    parameter integer COUNT = 4,   // words, >= 1
    parameter integer IW    = 16,  // bits per input word (signed)
    parameter integer OW    = 18   // output bits (signed), >= IW + $clog2(COUNT)
) (
    input  wire                  clk,
    input  wire                  ce,
    input  wire [COUNT*IW-1:0]   in,
    output wire signed [OW-1:0]  out
);
    function integer clog2(input integer v);
        integer t;
        begin
            clog2 = 0;
            for (t = v - 1; t > 0; t = t / 2) clog2 = clog2 + 1;
        end
    endfunction
    // words at level l: ceil(COUNT / 2^l)
    function integer words(input integer l);
        words = (COUNT + (1 << l) - 1) >> l;
    endfunction
    localparam integer LEVELS = clog2(COUNT);

    initial begin
        if (COUNT < 1 || IW < 1 || OW < IW + LEVELS) begin
            $error("add_tree: need COUNT >= 1 and OW >= IW + clog2(COUNT) (instance %m)");
            $finish;
        end
    end

    genvar l, i;
    generate
        for (l = 0; l <= LEVELS; l = l + 1) begin : g_lv
            wire [words(l)*OW-1:0] v;
            if (l == 0) begin : g_in
                for (i = 0; i < COUNT; i = i + 1) begin : g_ext
                    if (OW > IW) begin : g_sx
                        assign v[i*OW +: OW] = {{(OW-IW){in[i*IW + IW - 1]}}, in[i*IW +: IW]};
                    end else begin : g_eq
                        assign v[i*OW +: OW] = in[i*IW +: IW];
                    end
                end
            end else begin : g_add
                for (i = 0; i < words(l); i = i + 1) begin : g_node
                    reg signed [OW-1:0] s;
                    if (2 * i + 1 < words(l - 1)) begin : g_pair
                        always @(posedge clk) begin
                            if (ce) s <= $signed(g_lv[l-1].v[(2*i)*OW +: OW])
                                       + $signed(g_lv[l-1].v[(2*i+1)*OW +: OW]);
                        end
                    end else begin : g_pass
                        always @(posedge clk) begin
                            if (ce) s <= $signed(g_lv[l-1].v[(2*i)*OW +: OW]);
                        end
                    end
                    assign v[i*OW +: OW] = s;
                end
            end
        end
    endgenerate
    assign out = $signed(g_lv[LEVELS].v[0 +: OW]);
    generate
        if (LEVELS == 0) begin : g_wire
            wire unused_clk = &{1'b0, clk, ce};
        end
    endgenerate
endmodule

`resetall
