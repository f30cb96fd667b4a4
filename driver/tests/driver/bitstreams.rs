//! bitstreams/: the Tcl and every board's manifest describe the same design (the DMA's
//! LENGTH width, addresses, the interrupt plan, the clock, the core count, the file
//! names), and the Tcl's board selection accepts the listed boards and parts and refuses
//! others. The overlays are checked against the manifests by bitstreams/check.sh.

use std::path::{Path, PathBuf};
use std::process::Command;

use harrier_driver::fclk;
use harrier_driver::manifest::gic_of_irq_f2p;
use harrier_driver::Manifest;

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../bitstreams")
}

fn tcl() -> String {
    std::fs::read_to_string(dir().join("build_bd.tcl")).unwrap()
}

fn tcl_value(tcl: &str, name: &str) -> String {
    let line = tcl
        .lines()
        .find(|l| l.starts_with(&format!("set {name} ")))
        .unwrap_or_else(|| panic!("build_bd.tcl sets no {name}"));
    line.split_whitespace().nth(2).unwrap().to_string()
}

fn tcl_int(tcl: &str, name: &str) -> u64 {
    let v = tcl_value(tcl, name);
    match v.strip_prefix("0x") {
        Some(h) => u64::from_str_radix(h, 16).unwrap(),
        None => v.parse().unwrap(),
    }
}

/// One row of the Tcl's BOARDS table.
struct BoardRow {
    board: String,
    part: String,
    cores: usize,
    manifest: String,
    /// PS_CLK x the IO PLL's FBDIV, as the kernel computes it.
    io_pll_hz: u64,
    /// The cores are built with the per-cell grid (harris_core's GRID).
    grid: bool,
}

/// The Tcl's BOARDS table: board, part, board part, cores, manifest, PS_CLK, IO PLL FBDIV,
/// GRID.
fn boards(tcl: &str) -> Vec<BoardRow> {
    let start = tcl
        .find("set BOARDS {")
        .expect("build_bd.tcl has a BOARDS table");
    let body = &tcl[start + 12..start + tcl[start..].find("\n}").unwrap()];
    body.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            assert_eq!(f.len(), 8, "BOARDS row {l:?}");
            let ps_clk: u64 = f[5].parse().unwrap();
            let fbdiv: u64 = f[6].parse().unwrap();
            BoardRow {
                board: f[0].into(),
                part: f[1].into(),
                cores: f[3].parse().unwrap(),
                manifest: f[4].into(),
                io_pll_hz: ps_clk * fbdiv,
                grid: match f[7] {
                    "0" => false,
                    "1" => true,
                    g => panic!("BOARDS row {l:?}: GRID {g}"),
                },
            }
        })
        .collect()
}

#[test]
fn the_tcl_and_every_boards_manifest_agree() {
    let tcl = tcl();
    let rows = boards(&tcl);
    let names: Vec<&str> = rows.iter().map(|r| r.board.as_str()).collect();
    assert_eq!(
        names,
        [
            "zedboard",
            "zybo-z7-20",
            "pynq-z2",
            "zc706",
            "mini-itx",
            "zedboard-grid",
            "zybo-z7-20-grid",
            "pynq-z2-grid",
            "zc706-grid",
            "mini-itx-grid"
        ]
    );
    // Each grid build is a plain one's board with the grid: four cores on a Z-7020 (five
    // take 86% of its LUTs, over the 75% bar: hw/README.md), five on the larger parts.
    for r in rows.iter().filter(|r| r.grid) {
        let plain = rows
            .iter()
            .find(|p| !p.grid && format!("{}-grid", p.board) == r.board)
            .unwrap_or_else(|| panic!("{}: no plain build of its board", r.board));
        assert_eq!((&r.part, r.io_pll_hz), (&plain.part, plain.io_pll_hz));
        let want = if r.part.starts_with("xc7z020") { 4 } else { 5 };
        assert_eq!(r.cores, want, "{}", r.board);
    }
    let (core_base, dma_base) = (tcl_int(&tcl, "CORE_BASE"), tcl_int(&tcl, "DMA_BASE"));
    let stride = tcl_int(&tcl, "STRIDE");
    let length_bits = tcl_int(&tcl, "LENGTH_BITS");
    let fclk_hz = (tcl_value(&tcl, "FCLK_MHZ").parse::<f64>().unwrap() * 1e6) as u64;
    // What the Tcl does with those values, so that a number cannot drift from its use.
    for needle in [
        "CONFIG.c_sg_length_width $LENGTH_BITS",
        "CONFIG.PCW_FPGA0_PERIPHERAL_FREQMHZ $FCLK_MHZ",
        "CONFIG.FREQ_HZ $fclk_hz [get_bd_pins core$i/clk]",
        "[get_bd_pins irq_concat/In[expr {2 * $i + 1}]]",
        "[get_bd_pins irq_concat/In[expr {2 * $i + 2}]]",
        "[get_bd_pins irq_unused/dout] [get_bd_pins irq_concat/In0]",
        "CONFIG.c_m_axi_mm2s_data_width 64",
        "CONFIG.c_include_mm2s_dre 0",
        "write_hw_platform -fixed -include_bit",
        "if {$wns < 0 || $whs < 0}",
        "file rename -force $bit.bin [file join $out_dir harrier_$tag.bin]",
        // the core's ports behind register slices (hw/synth/xc7_sta.py times them so)
        "[get_bd_intf_pins core${i}_in_rs/M_AXIS] [get_bd_intf_pins core$i/s_axis]",
        "[get_bd_intf_pins core$i/m_axis] [get_bd_intf_pins core${i}_out_rs/S_AXIS]",
        "[get_bd_intf_pins core${i}_axil_rs/M_AXI] [get_bd_intf_pins core$i/s_axil]",
        "CONFIG.PCW_CRYSTAL_PERIPHERAL_FREQMHZ [expr {$PS_CLK_HZ / 1e6}]",
        "CONFIG.NMS_LOG 1 CONFIG.GRID $GRID] $core",
        "if {$fbdiv != $IO_PLL_FBDIV}",
    ] {
        assert!(tcl.contains(needle), "build_bd.tcl lacks {needle:?}");
    }
    assert_eq!(
        harrier_driver::axi_dma::ADDRESS_ALIGN,
        64 / 8,
        "the driver's DMA alignment is the Tcl's memory-map width"
    );
    for BoardRow {
        board,
        part,
        cores,
        manifest: file,
        grid,
        ..
    } in &rows
    {
        let m = Manifest::load(dir().join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert_eq!(&m.part, part, "{file}");
        // The identity the core reports: CAPS.GRID exactly where the Tcl builds the grid.
        let caps = harrier_sim::regs::CAPS_VALUE
            | if *grid {
                harrier_sim::regs::CAPS_GRID
            } else {
                0
            };
        for c in &m.cores {
            assert_eq!(c.caps, Some(caps), "{file} {}", c.name);
        }
        assert_eq!(m.bitstream, format!("harrier_{board}.bin"), "{file}");
        assert_eq!(m.cores.len(), *cores, "{file}");
        assert!(
            harrier_driver::os::pl::rate_matches(fclk_hz, m.pl_clock_hz),
            "{file}: pl_clock_hz {} vs the Tcl's FCLK {fclk_hz}",
            m.pl_clock_hz
        );
        for (i, c) in m.cores.iter().enumerate() {
            let n = i as u64;
            assert_eq!(c.dma_length_bits as u64, length_bits, "{file} {}", c.name);
            assert_eq!(c.core_base, core_base + n * stride, "{file} {}", c.name);
            assert_eq!(c.dma_base, dma_base + n * stride, "{file} {}", c.name);
            // IRQ_F2P[0] is left to PYNQ-Z2's base tree; core i has [1+2i] and [2+2i].
            assert_eq!(
                c.core_irq,
                gic_of_irq_f2p(1 + 2 * i as u32),
                "{file} {}",
                c.name
            );
            assert_eq!(
                c.dma_irq,
                gic_of_irq_f2p(2 + 2 * i as u32),
                "{file} {}",
                c.name
            );
            assert_ne!(c.core_irq, 61, "{file}: IRQ_F2P[0] is PYNQ-Z2's");
        }
    }
    // The agreed plan, spelled out: core0 62/63, ..., core3 68/84, core4 85/86.
    let m = Manifest::load(dir().join("manifest.toml")).unwrap();
    let irqs: Vec<(u32, u32)> = m.cores.iter().map(|c| (c.core_irq, c.dma_irq)).collect();
    assert_eq!(irqs, [(62, 63), (64, 65), (66, 67), (68, 84), (85, 86)]);
    // No manifest the Tcl does not build.
    for ent in std::fs::read_dir(dir()).unwrap() {
        let f = ent.unwrap().file_name().to_string_lossy().into_owned();
        if f.starts_with("manifest") && f.ends_with(".toml") {
            assert!(
                rows.iter().any(|r| r.manifest == f),
                "{f} is in no BOARDS row"
            );
        }
    }
}

/// Runs the Tcl's argument handling (everything before the first Vivado command) in tclsh.
fn select(args: &[&str]) -> Result<String, String> {
    let tcl = tcl();
    let start = tcl.find("set script_dir").unwrap();
    let end = tcl.find("puts \"build_bd.tcl: board").unwrap();
    let prefix = &tcl[start..end + tcl[end..].find('\n').unwrap()];
    let tmp = tempfile::tempdir().unwrap();
    // info script must name a file in bitstreams/ (the Tcl reads its manifest from there later).
    let script = tmp.path().join("select.tcl");
    std::fs::write(
        &script,
        format!(
            "{}\n",
            prefix.replace(
                "[info script]",
                &format!("{{{}}}", dir().join("build_bd.tcl").display())
            )
        ),
    )
    .unwrap();
    let out = Command::new("tclsh")
        .arg(&script)
        .args(args)
        .output()
        .expect("tclsh (scripts/setup.sh installs tcl)");
    let text =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    if out.status.success() {
        Ok(text)
    } else {
        Err(text)
    }
}

#[test]
fn the_tcl_accepts_every_listed_board_and_part_and_refuses_others() {
    for (args, want) in [
        (&["zedboard"][..], "board zedboard, part xc7z020clg484-1"),
        (
            &["zybo-z7-20"][..],
            "board zybo-z7-20, part xc7z020clg400-1",
        ),
        (&["pynq-z2"][..], "board pynq-z2, part xc7z020clg400-1"),
        (&["zc706"][..], "board zc706, part xc7z045ffg900-2"),
        (
            &["xc7z045ffg900-2"][..],
            "board zc706, part xc7z045ffg900-2, board part xilinx.com:zc706:part0:1.4",
        ),
        (
            &["xc7z100ffg900-2"][..],
            "board mini-itx, part xc7z100ffg900-2, board part em.avnet.com:mini_itx_7z100:part0:1.0",
        ),
        (
            &["xc7z020clg400-1", "tul.com.tw:pynq-z2:part0:1.0"][..],
            "board pynq-z2",
        ),
        (&["xc7z020clg484-1"][..], "board zedboard,"),
        (
            &["pynq-z2-grid"][..],
            "board pynq-z2-grid, part xc7z020clg400-1, board part tul.com.tw:pynq-z2:part0:1.0, 4 cores with the grid, manifest manifest-z7020-grid.toml",
        ),
        (
            &["zc706-grid"][..],
            "board zc706-grid, part xc7z045ffg900-2, board part xilinx.com:zc706:part0:1.4, 5 cores with the grid",
        ),
        // A part selects its board's plain build.
        (
            &["xc7z045ffg900-2"][..],
            "5 cores, manifest manifest-zc706.toml",
        ),
    ] {
        let out = select(args).unwrap_or_else(|e| panic!("{args:?}: {e}"));
        assert!(out.contains(want), "{args:?}: {out}");
    }
    for (args, want) in [
        (&["xc7z035ffg676-2"][..], "neither a board nor the part"),
        (&["zc702"][..], "neither a board nor the part"),
        (&["xc7z020clg400-1"][..], "several boards"),
    ] {
        let err = select(args).expect_err(&format!("{args:?} accepted"));
        assert!(err.contains(want), "{args:?}: {err}");
    }
}

/// Every `assigned-clock-rates` of an overlay (all must agree).
fn overlay_requests(file: &str) -> Vec<u64> {
    let text = std::fs::read_to_string(dir().join(file)).unwrap();
    text.lines()
        .filter_map(|l| l.trim().strip_prefix("assigned-clock-rates = <"))
        .map(|v| v.trim_end_matches(">;").parse().unwrap())
        .collect()
}

#[test]
fn the_overlays_fclk0_request_gets_io_pll_over_6_on_every_board() {
    // The kernel's rounding (driver/src/fclk.rs, clk-divider.c) on each board's IO PLL:
    // the overlays' request must give /6, at the manifest's rate.
    let rows = boards(&tcl());
    let mut plls: Vec<u64> = rows.iter().map(|r| r.io_pll_hz).collect();
    plls.sort();
    plls.dedup();
    assert_eq!(
        plls,
        fclk::BOARD_IO_PLLS_HZ,
        "fclk.rs's board PLLs are the Tcl's"
    );
    for file in ["harrier-overlay.dtso", "harrier-boot-overlay.dtso"] {
        let requests = overlay_requests(file);
        assert_eq!(requests.len(), 6, "{file}: the clock node and five cores");
        for request in requests {
            for r in &rows {
                let m = Manifest::load(dir().join(&r.manifest)).unwrap();
                let s = fclk::kernel_setting(r.io_pll_hz, request);
                assert_eq!(
                    s.div0 * s.div1,
                    6,
                    "{file} asks {request} Hz: on {} (IO PLL {} Hz) the kernel picks {s:?}",
                    r.board,
                    r.io_pll_hz
                );
                assert!(
                    harrier_driver::os::pl::rate_matches(s.rate, m.pl_clock_hz),
                    "{}: {} Hz vs pl_clock_hz {}",
                    r.board,
                    s.rate,
                    m.pl_clock_hz
                );
            }
        }
    }
}

/// Runs bitstreams/check.sh on a copy of bitstreams/ whose boot overlay `edit` changed.
fn check_sh_on(edit: impl Fn(String) -> String) -> (bool, String) {
    let tmp = tempfile::tempdir().unwrap();
    for ent in std::fs::read_dir(dir()).unwrap() {
        let p = ent.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if name.ends_with(".dtso") || name == "manifest.toml" {
            std::fs::copy(&p, tmp.path().join(&name)).unwrap();
        }
    }
    std::fs::create_dir(tmp.path().join("test")).unwrap();
    std::fs::copy(
        dir().join("test/zynq-base.dts"),
        tmp.path().join("test/zynq-base.dts"),
    )
    .unwrap();
    let boot = tmp.path().join("harrier-boot-overlay.dtso");
    std::fs::write(&boot, edit(std::fs::read_to_string(&boot).unwrap())).unwrap();
    let out = Command::new("bash")
        .arg(dir().join("check.sh"))
        .env("BITSTREAMS_DIR", tmp.path())
        .env("OUT_DIR", tmp.path().join("out"))
        .output()
        .expect("bash");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn check_sh_refuses_a_fixed_cma_pool_in_u_boots_relocation_window() {
    let (ok, err) = check_sh_on(|s| s);
    assert!(ok, "the shipped overlays: {err}");
    let fixed_at = |base: &str| {
        let base = base.to_string();
        move |s: String| {
            let s = s
                .replace(
                    "harrier-pool {",
                    &format!("harrier-pool@{} {{", base.trim_start_matches("0x")),
                )
                .replace(
                    "size = <0x02000000>;",
                    &format!("reg = <{base} 0x02000000>;"),
                );
            s.replace("alloc-ranges = <0x00000000 0x1c000000>;", "")
        }
    };
    // The pool as it was (0x1e000000, under fdt_high/initrd_high = 0x20000000): refused.
    let (ok, err) = check_sh_on(fixed_at("0x1e000000"));
    assert!(!ok, "a fixed pool at 0x1e000000 passed");
    assert!(err.contains("U-Boot's relocation window"), "{err}");
    // Ending at 0x1c000000 exactly is clear of it.
    let (ok, err) = check_sh_on(fixed_at("0x1a000000"));
    assert!(ok, "a fixed pool below the window: {err}");
}
