# harrier: the Vivado block design of the five-core PL image, from hw/rtl.
#
#   vivado -mode batch -source bitstreams/build_bd.tcl -tclargs <board | part> [board_part] [out_dir] [jobs]
#
#   board       one of the boards in BOARDS below (zedboard, zybo-z7-20, pynq-z2, zc706,
#               mini-itx), or its build with the per-cell grid (zedboard-grid, ...); its part
#               and Vivado board part are taken from the table.
#   part        or the FPGA part of one of those boards; with two boards on one part
#               (xc7z020clg400-1: Zybo Z7-20 and PYNQ-Z2) the board part decides. Any other
#               part is refused.
#   board_part  optional Vivado board part whose PS7 preset (DDR, MIO) is applied
#               (default: the board's, from the table; "-" = none: set the DDR by hand).
#   out_dir     default build/<board> beside this script
#   jobs        default 4
#
# Vivado cannot run in this project's CI: this script is checked by reading, not by
# running (see bitstreams/README.md); driver/tests/driver/bitstreams.rs checks it against
# every manifest. It writes <out_dir>/harrier_<board>.bit, harrier_<board>.xsa (the
# hardware platform for the FSBL, PetaLinux or Yocto) and, with bootgen on PATH,
# harrier_<board>.bin (what the FPGA manager loads and the manifest names; `harrier load`
# also converts a .bit itself). It fails when timing is not met (WNS or WHS < 0).
#
# The design, which the manifests and the overlays describe:
#   PS7: FCLK_CLK0 = 166.67 MHz (IO PLL 1000 MHz / 6), M_AXI_GP0 for the registers,
#        S_AXI_HP0..3 (64-bit) for the DMA, IRQ_F2P[10:0] from the PL.
#   core i (i = 0..4): harris_core (hw/rtl, module reference) at 0x43C0_0000 + i*0x1_0000
#        (4 KiB), behind AXI register slices on s_axis, m_axis and s_axil, its AXI DMA (direct register mode, LENGTH 23 bits, MM2S 8-bit stream,
#        S2MM 64-bit stream) at 0x4040_0000 + i*0x1_0000 (64 KiB), the DMA's MM2S and S2MM
#        memory masters on HP port (i mod 4).
#   interrupts: IRQ_F2P[0] unused (tied low; PYNQ-Z2's base device tree claims it with a
#        generic-uio "fabric" node, SPI 29), IRQ_F2P[1+2i] = core i irq,
#        IRQ_F2P[2+2i] = DMA i mm2s_introut | s2mm_introut.
#        IRQ_F2P[7:0] are GIC IDs 61..68, IRQ_F2P[15:8] are 84..91.

set script_dir [file dirname [file normalize [info script]]]
set rtl_dir    [file normalize [file join $script_dir .. hw rtl]]

# The boards this design is built for: name, part, Vivado board part ("-": none known;
# give it on the command line), cores, manifest, the PS_CLK crystal in Hz, the IO PLL's
# multiplier (IO PLL = PS_CLK x FBDIV, 1000 MHz on each; FCLK0 = IO PLL / 6) and GRID (1:
# harris_core's per-cell grid, CAPS.GRID; hw/README.md). A "-grid" row is a board's grid
# build, chosen by its name only (a part selects the board's plain build): four cores on a
# Z-7020 (five with the grid take 86% of its LUTs, four 70%; the bar is 75%), five on the
# larger parts. The four-core builds use the same overlays: core4's nodes are made and
# nothing opens them (harrier opens the manifest's cores). The kernel
# re-divides FCLK0 from that PLL when a tree asks a rate: driver/src/fclk.rs models its
# rounding, and driver/tests/driver/bitstreams.rs checks the overlays' request on every
# row's PLL. bitstreams/README.md cites each.
set BOARDS {
    zedboard        xc7z020clg484-1  avnet.com:zedboard:part0:1.4          5  manifest-zedboard.toml        33333333 30 0
    zybo-z7-20      xc7z020clg400-1  digilentinc.com:zybo-z7-20:part0:1.1  5  manifest-zybo-z7-20.toml      33333333 30 0
    pynq-z2         xc7z020clg400-1  tul.com.tw:pynq-z2:part0:1.0          5  manifest-z7020.toml           50000000 20 0
    zc706           xc7z045ffg900-2  xilinx.com:zc706:part0:1.4            5  manifest-zc706.toml           33333333 30 0
    mini-itx        xc7z100ffg900-2  em.avnet.com:mini_itx_7z100:part0:1.0 5  manifest.toml                 33333333 30 0
    zedboard-grid   xc7z020clg484-1  avnet.com:zedboard:part0:1.4          4  manifest-zedboard-grid.toml   33333333 30 1
    zybo-z7-20-grid xc7z020clg400-1  digilentinc.com:zybo-z7-20:part0:1.1  4  manifest-zybo-z7-20-grid.toml 33333333 30 1
    pynq-z2-grid    xc7z020clg400-1  tul.com.tw:pynq-z2:part0:1.0          4  manifest-z7020-grid.toml      50000000 20 1
    zc706-grid      xc7z045ffg900-2  xilinx.com:zc706:part0:1.4            5  manifest-zc706-grid.toml      33333333 30 1
    mini-itx-grid   xc7z100ffg900-2  em.avnet.com:mini_itx_7z100:part0:1.0 5  manifest-grid.toml            33333333 30 1
}

set what       [expr {[llength $argv] > 0 ? [lindex $argv 0] : "mini-itx"}]
set board_arg  [expr {[llength $argv] > 1 ? [lindex $argv 1] : ""}]
set matches {}
foreach {name bpart bboard ncores bmanifest bps_clk bfbdiv bgrid} $BOARDS {
    if {$what eq $name} {
        set matches [list [list $name $bpart $bboard $ncores $bmanifest $bps_clk $bfbdiv $bgrid]]
        break
    }
    if {$what eq $bpart && !$bgrid && ($board_arg eq "" || $board_arg eq $bboard || $bboard eq "-")} {
        lappend matches [list $name $bpart $bboard $ncores $bmanifest $bps_clk $bfbdiv $bgrid]
    }
}
if {[llength $matches] == 0} {
    error "build_bd.tcl: $what is neither a board nor the part of one (boards: [lmap {n p b c m x f g} $BOARDS {set n}]; parts: [lsort -unique [lmap {n p b c m x f g} $BOARDS {set p}]])"
}
if {[llength $matches] > 1} {
    error "build_bd.tcl: part $what is on several boards ([lmap m $matches {lindex $m 0}]): give the board name or its board part"
}
lassign [lindex $matches 0] tag part board_part NUM_CORES manifest PS_CLK_HZ IO_PLL_FBDIV GRID
if {$board_arg ne ""} { set board_part $board_arg }
if {$board_part eq "-"} { set board_part "" }
set out_dir    [expr {[llength $argv] > 2 ? [lindex $argv 2] : [file join $script_dir build $tag]}]
set jobs       [expr {[llength $argv] > 3 ? [lindex $argv 3] : 4}]
puts "build_bd.tcl: board $tag, part $part, board part [expr {$board_part eq "" ? "none" : $board_part}], $NUM_CORES cores[expr {$GRID ? " with the grid" : ""}], manifest $manifest"

set LENGTH_BITS    23     ;# >= 19: a 1241x376 frame (466,616 bytes) in one transfer; 2048x2048 needs 23
set FCLK_MHZ       166.666666
set CORE_BASE      0x43C00000
set DMA_BASE       0x40400000
set STRIDE         0x00010000

# --- project and sources --------------------------------------------------------------
create_project harrier_$tag [file join $out_dir project] -part $part -force
if {$board_part ne ""} {
    set_property board_part $board_part [current_project]
}
set sources [glob -directory $rtl_dir *.v]
add_files -norecurse $sources
add_files -norecurse [file join $rtl_dir harris_regs.vh]
set_property file_type {Verilog Header} [get_files harris_regs.vh]
set_property include_dirs $rtl_dir [current_fileset]
update_compile_order -fileset sources_1

create_bd_design harrier

# --- PS7 ------------------------------------------------------------------------------
set ps [create_bd_cell -type ip -vlnv xilinx.com:ip:processing_system7:5.5 ps7]
apply_bd_automation -rule xilinx.com:bd_rule:processing_system7 \
    -config [list make_external "FIXED_IO, DDR" apply_board_preset [expr {$board_part ne "" ? 1 : 0}] Master Disable Slave Disable] $ps
set_property -dict [list \
    CONFIG.PCW_CRYSTAL_PERIPHERAL_FREQMHZ [expr {$PS_CLK_HZ / 1e6}] \
    CONFIG.PCW_FPGA0_PERIPHERAL_FREQMHZ $FCLK_MHZ \
    CONFIG.PCW_EN_CLK0_PORT 1 \
    CONFIG.PCW_EN_RST0_PORT 1 \
    CONFIG.PCW_USE_M_AXI_GP0 1 \
    CONFIG.PCW_USE_S_AXI_HP0 1 CONFIG.PCW_S_AXI_HP0_DATA_WIDTH 64 \
    CONFIG.PCW_USE_S_AXI_HP1 1 CONFIG.PCW_S_AXI_HP1_DATA_WIDTH 64 \
    CONFIG.PCW_USE_S_AXI_HP2 1 CONFIG.PCW_S_AXI_HP2_DATA_WIDTH 64 \
    CONFIG.PCW_USE_S_AXI_HP3 1 CONFIG.PCW_S_AXI_HP3_DATA_WIDTH 64 \
    CONFIG.PCW_USE_FABRIC_INTERRUPT 1 \
    CONFIG.PCW_IRQ_F2P_INTR 1 \
] $ps

set clk  [get_bd_pins ps7/FCLK_CLK0]
set rst  [create_bd_cell -type ip -vlnv xilinx.com:ip:proc_sys_reset:5.0 rst_fclk0]
connect_bd_net $clk [get_bd_pins rst_fclk0/slowest_sync_clk]
connect_bd_net [get_bd_pins ps7/FCLK_RESET0_N] [get_bd_pins rst_fclk0/ext_reset_in]
set aresetn [get_bd_pins rst_fclk0/peripheral_aresetn]
set ic_aresetn [get_bd_pins rst_fclk0/interconnect_aresetn]
set reset_hi [get_bd_pins rst_fclk0/peripheral_reset]
connect_bd_net $clk [get_bd_pins ps7/M_AXI_GP0_ACLK]
foreach hp {0 1 2 3} {
    connect_bd_net $clk [get_bd_pins ps7/S_AXI_HP${hp}_ACLK]
}

# --- register interconnect: GP0 -> 5 DMAs + 5 cores ------------------------------------
set gp [create_bd_cell -type ip -vlnv xilinx.com:ip:axi_interconnect:2.1 gp0_ic]
set_property CONFIG.NUM_MI [expr {2 * $NUM_CORES}] $gp
connect_bd_intf_net [get_bd_intf_pins ps7/M_AXI_GP0] [get_bd_intf_pins gp0_ic/S00_AXI]
connect_bd_net $clk [get_bd_pins gp0_ic/ACLK] [get_bd_pins gp0_ic/S00_ACLK]
connect_bd_net $ic_aresetn [get_bd_pins gp0_ic/ARESETN]
connect_bd_net $aresetn [get_bd_pins gp0_ic/S00_ARESETN]

# --- memory interconnects: one per HP port ---------------------------------------------
array set hp_users {}
for {set i 0} {$i < $NUM_CORES} {incr i} {
    lappend hp_users([expr {$i % 4}]) $i
}
foreach hp {0 1 2 3} {
    set n [expr {2 * [llength $hp_users($hp)]}]
    set ic [create_bd_cell -type ip -vlnv xilinx.com:ip:axi_interconnect:2.1 hp${hp}_ic]
    set_property -dict [list CONFIG.NUM_SI $n CONFIG.NUM_MI 1] $ic
    connect_bd_intf_net [get_bd_intf_pins hp${hp}_ic/M00_AXI] [get_bd_intf_pins ps7/S_AXI_HP${hp}]
    connect_bd_net $clk [get_bd_pins hp${hp}_ic/ACLK] [get_bd_pins hp${hp}_ic/M00_ACLK]
    connect_bd_net $ic_aresetn [get_bd_pins hp${hp}_ic/ARESETN]
    connect_bd_net $aresetn [get_bd_pins hp${hp}_ic/M00_ARESETN]
    for {set s 0} {$s < $n} {incr s} {
        connect_bd_net $clk [get_bd_pins hp${hp}_ic/[format S%02d_ACLK $s]]
        connect_bd_net $aresetn [get_bd_pins hp${hp}_ic/[format S%02d_ARESETN $s]]
    }
}

# --- interrupts -----------------------------------------------------------------------
# IRQ_F2P[0] is tied low: PYNQ-Z2's base tree claims it (generic-uio "fabric", SPI 29).
set cc [create_bd_cell -type ip -vlnv xilinx.com:ip:xlconcat:2.1 irq_concat]
set_property CONFIG.NUM_PORTS [expr {2 * $NUM_CORES + 1}] $cc
connect_bd_net [get_bd_pins irq_concat/dout] [get_bd_pins ps7/IRQ_F2P]
set irq_low [create_bd_cell -type ip -vlnv xilinx.com:ip:xlconstant:1.1 irq_unused]
set_property -dict [list CONFIG.CONST_VAL 0 CONFIG.CONST_WIDTH 1] $irq_low
connect_bd_net [get_bd_pins irq_unused/dout] [get_bd_pins irq_concat/In0]

# The cores' clock rate comes from the PS (what the PS7 really makes of FCLK_MHZ), not
# from a constant; the manifest's pl_clock_hz must agree with it.
set fclk_hz [get_property CONFIG.FREQ_HZ [get_bd_pins ps7/FCLK_CLK0]]
set f [open [file join $script_dir $manifest] r]
set manifest_text [read $f]
close $f
if {![regexp {pl_clock_hz\s*=\s*([0-9_]+)} $manifest_text -> manifest_hz]} {
    error "build_bd.tcl: $manifest has no pl_clock_hz"
}
set manifest_hz [string map {_ ""} $manifest_hz]
if {abs($fclk_hz - $manifest_hz) * 200 > $manifest_hz} {
    error "build_bd.tcl: FCLK_CLK0 runs at $fclk_hz Hz, $manifest says pl_clock_hz = $manifest_hz"
}
# The IO PLL the board table says (the kernel re-divides FCLK0 from it: driver/src/fclk.rs).
set fbdiv [get_property CONFIG.PCW_IOPLL_CTRL_FBDIV $ps]
if {$fbdiv != $IO_PLL_FBDIV} {
    error "build_bd.tcl: the PS7 sets the IO PLL to PS_CLK x $fbdiv, the BOARDS table says x $IO_PLL_FBDIV"
}

# --- the five cores -------------------------------------------------------------------
for {set i 0} {$i < $NUM_CORES} {incr i} {
    # AXI DMA, direct register mode.
    set dma [create_bd_cell -type ip -vlnv xilinx.com:ip:axi_dma:7.1 dma$i]
    set_property -dict [list \
        CONFIG.c_include_sg 0 \
        CONFIG.c_sg_length_width $LENGTH_BITS \
        CONFIG.c_sg_include_stscntrl_strm 0 \
        CONFIG.c_include_mm2s 1 \
        CONFIG.c_include_s2mm 1 \
        CONFIG.c_m_axi_mm2s_data_width 64 \
        CONFIG.c_m_axis_mm2s_tdata_width 8 \
        CONFIG.c_mm2s_burst_size 64 \
        CONFIG.c_m_axi_s2mm_data_width 64 \
        CONFIG.c_s_axis_s2mm_tdata_width 64 \
        CONFIG.c_s2mm_burst_size 64 \
        CONFIG.c_include_mm2s_dre 0 \
        CONFIG.c_include_s2mm_dre 0 \
        CONFIG.c_addr_width 32 \
    ] $dma
    connect_bd_net $clk [get_bd_pins dma$i/s_axi_lite_aclk] [get_bd_pins dma$i/m_axi_mm2s_aclk] [get_bd_pins dma$i/m_axi_s2mm_aclk]
    connect_bd_net $aresetn [get_bd_pins dma$i/axi_resetn]

    # The Harris core from hw/rtl (s_axis_*, m_axis_*, s_axil_* are inferred as AXI
    # interfaces from their prefixes; rst is synchronous, active high).
    set core [create_bd_cell -type module -reference harris_core core$i]
    set_property -dict [list CONFIG.MAX_WIDTH 2048 CONFIG.MAX_HEIGHT 2048 CONFIG.NMS_LOG 1 CONFIG.GRID $GRID] $core
    set_property CONFIG.POLARITY ACTIVE_HIGH [get_bd_pins core$i/rst]
    set_property CONFIG.ASSOCIATED_BUSIF {s_axis:m_axis:s_axil} [get_bd_pins core$i/clk]
    set_property CONFIG.ASSOCIATED_RESET {rst} [get_bd_pins core$i/clk]
    set_property CONFIG.FREQ_HZ $fclk_hz [get_bd_pins core$i/clk]
    connect_bd_net $clk [get_bd_pins core$i/clk]
    connect_bd_net $reset_hi [get_bd_pins core$i/rst]

    # Each port of the core goes through a fully registered AXI register slice
    # (REG_CONFIG / REG_* = 1): no path from the DMA or the interconnect reaches the core's
    # logic unregistered, as hw/synth/xc7_sta.py assumes when it times the core's ports.
    foreach {rs vlnv} {in_rs axis_register_slice:1.1 out_rs axis_register_slice:1.1 \
                       axil_rs axi_register_slice:2.1} {
        set c [create_bd_cell -type ip -vlnv xilinx.com:ip:$vlnv core${i}_$rs]
        if {$rs eq "axil_rs"} {
            set_property -dict [list CONFIG.PROTOCOL AXI4LITE CONFIG.REG_AW 1 CONFIG.REG_AR 1 \
                CONFIG.REG_W 1 CONFIG.REG_R 1 CONFIG.REG_B 1] $c
        } else {
            set_property CONFIG.REG_CONFIG 1 $c
        }
        connect_bd_net $clk [get_bd_pins core${i}_$rs/aclk]
        connect_bd_net $aresetn [get_bd_pins core${i}_$rs/aresetn]
    }

    # Streams: pixels MM2S -> core, records core -> S2MM (TKEEP all ones from the core).
    connect_bd_intf_net [get_bd_intf_pins dma$i/M_AXIS_MM2S] [get_bd_intf_pins core${i}_in_rs/S_AXIS]
    connect_bd_intf_net [get_bd_intf_pins core${i}_in_rs/M_AXIS] [get_bd_intf_pins core$i/s_axis]
    connect_bd_intf_net [get_bd_intf_pins core$i/m_axis] [get_bd_intf_pins core${i}_out_rs/S_AXIS]
    connect_bd_intf_net [get_bd_intf_pins core${i}_out_rs/M_AXIS] [get_bd_intf_pins dma$i/S_AXIS_S2MM]

    # Registers on GP0.
    connect_bd_intf_net [get_bd_intf_pins gp0_ic/[format M%02d_AXI [expr {2 * $i}]]] [get_bd_intf_pins dma$i/S_AXI_LITE]
    connect_bd_intf_net [get_bd_intf_pins gp0_ic/[format M%02d_AXI [expr {2 * $i + 1}]]] [get_bd_intf_pins core${i}_axil_rs/S_AXI]
    connect_bd_intf_net [get_bd_intf_pins core${i}_axil_rs/M_AXI] [get_bd_intf_pins core$i/s_axil]
    foreach m [list [expr {2 * $i}] [expr {2 * $i + 1}]] {
        connect_bd_net $clk [get_bd_pins gp0_ic/[format M%02d_ACLK $m]]
        connect_bd_net $aresetn [get_bd_pins gp0_ic/[format M%02d_ARESETN $m]]
    }

    # Memory on HP (i mod 4).
    set hp [expr {$i % 4}]
    set slot [expr {2 * [lsearch $hp_users($hp) $i]}]
    connect_bd_intf_net [get_bd_intf_pins dma$i/M_AXI_MM2S] [get_bd_intf_pins hp${hp}_ic/[format S%02d_AXI $slot]]
    connect_bd_intf_net [get_bd_intf_pins dma$i/M_AXI_S2MM] [get_bd_intf_pins hp${hp}_ic/[format S%02d_AXI [expr {$slot + 1}]]]

    # Interrupts: the core's, then its DMA's two OR'd into one (one UIO device, one IRQ).
    set or [create_bd_cell -type ip -vlnv xilinx.com:ip:util_vector_logic:2.0 dma${i}_irq_or]
    set_property -dict [list CONFIG.C_OPERATION or CONFIG.C_SIZE 1] $or
    connect_bd_net [get_bd_pins dma$i/mm2s_introut] [get_bd_pins dma${i}_irq_or/Op1]
    connect_bd_net [get_bd_pins dma$i/s2mm_introut] [get_bd_pins dma${i}_irq_or/Op2]
    connect_bd_net [get_bd_pins core$i/irq] [get_bd_pins irq_concat/In[expr {2 * $i + 1}]]
    connect_bd_net [get_bd_pins dma${i}_irq_or/Res] [get_bd_pins irq_concat/In[expr {2 * $i + 2}]]
}

# --- addresses (the manifest's core_base / dma_base) ----------------------------------
for {set i 0} {$i < $NUM_CORES} {incr i} {
    assign_bd_address -offset [format 0x%08X [expr {$DMA_BASE + $i * $STRIDE}]] -range 64K \
        -target_address_space [get_bd_addr_spaces ps7/Data] [get_bd_addr_segs dma$i/S_AXI_LITE/Reg]
    assign_bd_address -offset [format 0x%08X [expr {$CORE_BASE + $i * $STRIDE}]] -range 4K \
        -target_address_space [get_bd_addr_spaces ps7/Data] [get_bd_addr_segs core$i/s_axil/reg0]
}
# Each DMA master sees all of DDR through its HP port.
assign_bd_address

validate_bd_design
save_bd_design

# --- synthesis, implementation, bitstream ----------------------------------------------
set bd_file [get_files harrier.bd]
generate_target all $bd_file
set wrapper [make_wrapper -files $bd_file -top]
add_files -norecurse $wrapper
set_property top harrier_wrapper [current_fileset]
update_compile_order -fileset sources_1

launch_runs impl_1 -to_step write_bitstream -jobs $jobs
wait_on_run impl_1
if {[get_property PROGRESS [get_runs impl_1]] ne "100%"} {
    error "build_bd.tcl: implementation did not finish (see [file join $out_dir project])"
}
open_run impl_1
report_utilization -file [file join $out_dir utilization_$tag.rpt]
report_timing_summary -file [file join $out_dir timing_$tag.rpt]
# Timing gate: a bitstream that misses timing computes wrong corners at 166.67 MHz.
set wns [get_property STATS.WNS [get_runs impl_1]]
set whs [get_property STATS.WHS [get_runs impl_1]]
if {$wns < 0 || $whs < 0} {
    error "build_bd.tcl: timing not met (WNS $wns ns, WHS $whs ns; see [file join $out_dir timing_$tag.rpt])"
}
set bit [file join $out_dir harrier_$tag.bit]
file copy -force [glob [file join $out_dir project harrier_$tag.runs impl_1 *.bit]] $bit
# The hardware platform (PS7 configuration, address map, bitstream) for FSBL/PetaLinux/Yocto.
write_hw_platform -fixed -include_bit -force -file [file join $out_dir harrier_$tag.xsa]

# The FPGA manager wants the .bin: header stripped, 32-bit words byte-swapped.
if {[auto_execok bootgen] ne ""} {
    set bif [file join $out_dir harrier_$tag.bif]
    set f [open $bif w]
    puts $f "all:\n{\n  $bit\n}"
    close $f
    exec bootgen -image $bif -arch zynq -process_bitstream bin -w on
    # bootgen writes <bit>.bin; the manifest names harrier_<board>.bin.
    file rename -force $bit.bin [file join $out_dir harrier_$tag.bin]
    puts "build_bd.tcl: wrote $bit, harrier_$tag.xsa and harrier_$tag.bin (WNS $wns ns)"
} else {
    puts "build_bd.tcl: wrote $bit (no bootgen: `harrier load $bit` converts it)"
}
