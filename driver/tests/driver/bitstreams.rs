//! bitstreams/: the Tcl, the overlays and the manifests describe the same design.

use std::path::{Path, PathBuf};

use harrier_driver::Manifest;

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../bitstreams")
}

fn tcl_value(tcl: &str, name: &str) -> u64 {
    let line = tcl
        .lines()
        .find(|l| l.starts_with(&format!("set {name} ")))
        .unwrap_or_else(|| panic!("build_bd.tcl sets no {name}"));
    let v = line.split_whitespace().nth(2).unwrap();
    match v.strip_prefix("0x") {
        Some(h) => u64::from_str_radix(h, 16).unwrap(),
        None => v.parse().unwrap(),
    }
}

/// GIC interrupt ID of IRQ_F2P[n] on the Zynq-7000.
fn gic(n: u32) -> u32 {
    if n < 8 {
        61 + n
    } else {
        84 + (n - 8)
    }
}

#[test]
fn tcl_overlays_and_manifests_agree() {
    let tcl = std::fs::read_to_string(dir().join("build_bd.tcl")).unwrap();
    let overlays = ["harrier-overlay.dtso", "harrier-boot-overlay.dtso"]
        .map(|f| std::fs::read_to_string(dir().join(f)).unwrap());
    let (core_base, dma_base) = (tcl_value(&tcl, "CORE_BASE"), tcl_value(&tcl, "DMA_BASE"));
    let stride = tcl_value(&tcl, "STRIDE");
    let n = tcl_value(&tcl, "NUM_CORES") as usize;
    for (file, prefix) in [
        ("manifest.toml", "xc7z100"),
        ("manifest-z7020.toml", "xc7z020"),
    ] {
        let m = Manifest::load(dir().join(file)).unwrap();
        assert!(m.part.starts_with(prefix), "{file}: {}", m.part);
        assert!(
            tcl.contains(&format!("{prefix}* {{ set tag")),
            "the Tcl builds {prefix}"
        );
        assert_eq!(m.cores.len(), n, "{file}");
        assert!(tcl.contains("CONFIG.PCW_FPGA0_PERIPHERAL_FREQMHZ $FCLK_MHZ"));
        assert_eq!(m.pl_clock_hz / 1_000_000, 166);
        for (i, c) in m.cores.iter().enumerate() {
            let i64_ = i as u64;
            assert_eq!(
                c.dma_length_bits as u64,
                tcl_value(&tcl, "LENGTH_BITS"),
                "{file}"
            );
            assert_eq!(c.core_base, core_base + i64_ * stride, "{file} {}", c.name);
            assert_eq!(c.dma_base, dma_base + i64_ * stride, "{file} {}", c.name);
            assert_eq!(c.core_irq, gic(2 * i as u32), "{file} {}", c.name);
            assert_eq!(c.dma_irq, gic(2 * i as u32 + 1), "{file} {}", c.name);
            for o in &overlays {
                for (name, base, irq) in [
                    (&c.core_uio, c.core_base, c.core_irq),
                    (&c.dma_uio, c.dma_base, c.dma_irq),
                ] {
                    let node = format!("{name}@{base:08x} {{");
                    let at = o
                        .find(&node)
                        .unwrap_or_else(|| panic!("overlay lacks {node}"));
                    let body = &o[at..at + o[at..].find("};").unwrap()];
                    assert!(body.contains("compatible = \"generic-uio\";"), "{node}");
                    assert!(body.contains(&format!("reg = <0x{base:08x} ")), "{node}");
                    assert!(
                        body.contains(&format!("interrupts = <0 {} 4>;", irq - 32)),
                        "{node}"
                    );
                }
                for b in [&c.input_buffer, &c.output_buffer] {
                    assert!(
                        o.contains(&format!("device-name = \"{b}\";")),
                        "overlay lacks {b}"
                    );
                }
            }
        }
    }
}
