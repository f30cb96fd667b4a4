//! The bitstream manifest (TOML): which part and bitstream, and for each core the UIO
//! device names of the core and its DMA, the u-dma-buf buffers, the expected identity,
//! the DMA's LENGTH width and the interrupts. `bitstreams/manifest.toml` is the shipped
//! design's; `bitstreams/README.md` documents every field.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{DriverError, Result};
use crate::harris::KNOWN_MAJOR;

/// The manifest format this parser reads.
pub const FORMAT: u32 = 1;

/// The largest manifest file read, bytes (the shipped one is a few kilobytes).
pub const MAX_MANIFEST_FILE: u64 = 1 << 20;

/// The device model's PL clock (the shipped design's FCLK0, 1000 MHz / 6).
pub const MODEL_PL_CLOCK_HZ: u64 = 166_666_666;

/// The GIC interrupt ID (SPI + 32) of the Zynq-7000's `IRQ_F2P[n]`: `[7:0]` are 61..68,
/// `[15:8]` are 84..91 (UG585, table 7-4).
pub fn gic_of_irq_f2p(n: u32) -> u32 {
    if n < 8 {
        61 + n
    } else {
        84 + (n - 8)
    }
}

/// A bitstream's description.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Manifest format version, [`FORMAT`].
    pub format: u32,
    /// Design name.
    pub design: String,
    /// FPGA part, e.g. `xc7z100ffg900-2`.
    pub part: String,
    /// Bitstream file (`.bin` or `.bit`), relative to the manifest's folder.
    pub bitstream: String,
    /// Device-tree overlay blob, relative to the manifest's folder.
    #[serde(default)]
    pub overlay: Option<String>,
    /// PL clock of the cores in Hz.
    pub pl_clock_hz: u64,
    /// The cores.
    #[serde(rename = "core")]
    pub cores: Vec<CoreEntry>,
}

/// One core of the design: a Harris core, its AXI DMA, their interrupts and buffers.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoreEntry {
    /// Name used in messages and by the runtime.
    pub name: String,
    /// UIO device name of the Harris core's register window (`/sys/class/uio/uioN/name`).
    pub core_uio: String,
    /// UIO device name of the AXI DMA.
    pub dma_uio: String,
    /// u-dma-buf buffer for the pixels (MM2S source).
    pub input_buffer: String,
    /// u-dma-buf buffer for the records (S2MM destination).
    pub output_buffer: String,
    /// Size of the input buffer in the overlay, bytes.
    pub input_bytes: usize,
    /// Size of the output buffer in the overlay, bytes.
    pub output_bytes: usize,
    /// Expected ID register.
    pub id: u32,
    /// Expected VERSION register.
    pub version: u32,
    /// Expected CAPS register, if checked.
    #[serde(default)]
    pub caps: Option<u32>,
    /// The AXI DMA's LENGTH width in bits (`c_sg_length_width`, 8..=26).
    pub dma_length_bits: u32,
    /// Physical base of the core's registers (for documentation and `harrier probe`).
    pub core_base: u64,
    /// Physical base of the DMA's registers.
    pub dma_base: u64,
    /// GIC interrupt (SPI number) of the core.
    pub core_irq: u32,
    /// GIC interrupt (SPI number) of the DMA (MM2S and S2MM OR'd).
    pub dma_irq: u32,
    /// The manifest's `pl_clock_hz`, copied here when the manifest is read (not a key of
    /// `[[core]]`): [`crate::Core::open`] checks the PL clock against it.
    #[serde(skip)]
    pub pl_clock_hz: u64,
}

impl Manifest {
    /// Parses and validates a manifest.
    pub fn parse(text: &str) -> Result<Manifest> {
        Self::parse_at(text, None)
    }

    fn parse_at(text: &str, path: Option<&Path>) -> Result<Manifest> {
        let err = |message: String| DriverError::Manifest {
            path: path.map(Path::to_path_buf),
            message,
        };
        let mut m: Manifest = toml::from_str(text).map_err(|e| err(e.to_string()))?;
        m.validate().map_err(err)?;
        for c in &mut m.cores {
            c.pl_clock_hz = m.pl_clock_hz;
        }
        Ok(m)
    }

    /// Reads (a regular file of at most [`MAX_MANIFEST_FILE`] bytes), parses and
    /// validates a manifest file.
    pub fn load(path: impl AsRef<Path>) -> Result<Manifest> {
        let path = path.as_ref();
        let text = crate::file::read_bounded(path, MAX_MANIFEST_FILE)
            .map_err(|e| DriverError::io(path, e))?;
        Self::parse_at(&text, Some(path))
    }

    /// The bitstream's path, given the manifest's own.
    pub fn bitstream_path(&self, manifest_path: &Path) -> PathBuf {
        manifest_path
            .parent()
            .unwrap_or(Path::new("."))
            .join(&self.bitstream)
    }

    /// The manifest as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a manifest always serialises")
    }

    /// A manifest for the device model: `n` cores with the shipped design's names, the
    /// identity of this register map, 23-bit LENGTH, and buffers for a 2048x2048 frame.
    pub fn model(n: usize) -> Manifest {
        Manifest {
            format: FORMAT,
            design: "harrier-device-model".into(),
            part: "model".into(),
            bitstream: "none.bin".into(),
            overlay: None,
            pl_clock_hz: MODEL_PL_CLOCK_HZ,
            cores: (0..n)
                .map(|i| CoreEntry {
                    name: format!("core{i}"),
                    core_uio: format!("harrier-core{i}"),
                    dma_uio: format!("harrier-dma{i}"),
                    input_buffer: format!("harrier-in{i}"),
                    output_buffer: format!("harrier-out{i}"),
                    input_bytes: 1 << 22,
                    output_bytes: 1 << 18,
                    id: harrier_sim::regs::ID_VALUE,
                    version: harrier_sim::regs::VERSION_VALUE,
                    // the model is a grid build (SimCore adapts per core)
                    caps: Some(harrier_sim::regs::CAPS_VALUE | harrier_sim::regs::CAPS_GRID),
                    dma_length_bits: 23,
                    core_base: 0x43C0_0000 + 0x1_0000 * i as u64,
                    dma_base: 0x4040_0000 + 0x1_0000 * i as u64,
                    core_irq: gic_of_irq_f2p(1 + 2 * i as u32),
                    dma_irq: gic_of_irq_f2p(2 + 2 * i as u32),
                    pl_clock_hz: MODEL_PL_CLOCK_HZ,
                })
                .collect(),
        }
    }

    /// Checks what the types cannot: the format, unique names, sane widths and sizes.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if self.format != FORMAT {
            return Err(format!(
                "format = {} is not the format this driver reads ({FORMAT})",
                self.format
            ));
        }
        if self.cores.is_empty() {
            return Err("no [[core]] entries".into());
        }
        if self.pl_clock_hz == 0 {
            return Err("pl_clock_hz must be positive".into());
        }
        let mut names = HashSet::new();
        let mut uios = HashSet::new();
        let mut bufs = HashSet::new();
        let mut irqs = HashSet::new();
        for (i, c) in self.cores.iter().enumerate() {
            let at = |field: &str| format!("core {i} ({}): {field}", c.name);
            if c.name.is_empty() || !names.insert(c.name.as_str()) {
                return Err(at("name is empty or used twice"));
            }
            for u in [&c.core_uio, &c.dma_uio] {
                if u.is_empty() || !uios.insert(u.as_str()) {
                    return Err(at(&format!("UIO name {u:?} is empty or used twice")));
                }
            }
            for b in [&c.input_buffer, &c.output_buffer] {
                if b.is_empty() || !bufs.insert(b.as_str()) {
                    return Err(at(&format!("buffer name {b:?} is empty or used twice")));
                }
            }
            for q in [c.core_irq, c.dma_irq] {
                if !irqs.insert(q) {
                    return Err(at(&format!("interrupt {q} is used twice")));
                }
            }
            if !(8..=26).contains(&c.dma_length_bits) {
                return Err(at(&format!(
                    "dma_length_bits = {} is outside the AXI DMA's 8..=26",
                    c.dma_length_bits
                )));
            }
            if c.version >> 16 != KNOWN_MAJOR {
                return Err(at(&format!(
                    "version = {:#010x}: register-map major {} is not the one this driver knows ({KNOWN_MAJOR})",
                    c.version,
                    c.version >> 16
                )));
            }
            if c.output_bytes < harrier_sim::record::RECORD_BYTES {
                return Err(at("output_bytes is smaller than one record"));
            }
            if c.input_bytes == 0 {
                return Err(at("input_bytes is 0"));
            }
        }
        Ok(())
    }
}

/// A UIO device or u-dma-buf buffer of harrier's: one that `manifest` names (without a
/// manifest, any whose name starts with `harrier`).
pub fn names_device(manifest: Option<&Manifest>, name: &str) -> bool {
    match manifest {
        Some(m) => m.cores.iter().any(|c| {
            crate::os::uio::name_matches(name, &c.core_uio)
                || crate::os::uio::name_matches(name, &c.dma_uio)
                || name == c.input_buffer
                || name == c.output_buffer
        }),
        None => name.starts_with("harrier"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `load` on `path`, in a thread, so that a read that blocks fails the test instead of
    /// hanging it.
    fn load_within_5s(path: &Path) -> Result<Manifest> {
        let (tx, rx) = std::sync::mpsc::channel();
        let p = path.to_path_buf();
        std::thread::spawn(move || tx.send(Manifest::load(&p)).ok());
        rx.recv_timeout(std::time::Duration::from_secs(5))
            .expect("Manifest::load returned within 5 s")
    }

    #[test]
    fn hostile_manifest_files_are_refused_quickly() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("fifo");
        nix::unistd::mkfifo(&fifo, nix::sys::stat::Mode::S_IRWXU).unwrap();
        let big = dir.path().join("big.toml");
        std::fs::write(&big, vec![b'#'; MAX_MANIFEST_FILE as usize + 1]).unwrap();
        for (path, why) in [
            (Path::new("/dev/zero"), "not a regular file"),
            (fifo.as_path(), "not a regular file"),
            (big.as_path(), "more than the 1048576"),
        ] {
            let e = load_within_5s(path).unwrap_err().to_string();
            assert!(e.contains(why), "{}: {e}", path.display());
        }
    }

    #[test]
    fn model_manifest_round_trips() {
        let m = Manifest::model(5);
        let back = Manifest::parse(&m.to_toml()).unwrap();
        assert_eq!(back, m);
    }

    #[test]
    fn shipped_manifests_parse() {
        for f in [
            "manifest.toml",
            "manifest-z7020.toml",
            "manifest-zedboard.toml",
            "manifest-zybo-z7-20.toml",
            "manifest-zc706.toml",
        ] {
            let p = Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../bitstreams")
                .join(f);
            let m = Manifest::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            assert_eq!(m.cores.len(), 5, "{f}");
            assert!(m.cores.iter().all(|c| c.dma_length_bits >= 19), "{f}");
            assert_eq!(m.pl_clock_hz, 166_666_666, "{f}");
        }
    }

    fn expect_err(text: &str, needle: &str) {
        match Manifest::parse(text) {
            Ok(_) => panic!("accepted: {text}"),
            Err(e) => {
                let s = e.to_string();
                assert!(s.contains(needle), "{s:?} lacks {needle:?}");
            }
        }
    }

    #[test]
    fn bad_manifests_are_rejected_with_the_field_named() {
        let good = Manifest::model(2).to_toml();
        expect_err("this is not toml", "manifest");
        expect_err(&good.replace("format = 1", "format = 2"), "format = 2");
        expect_err(
            &good.replace("dma_length_bits = 23", "dma_length_bits = 30"),
            "dma_length_bits = 30",
        );
        expect_err(&good.replace("harrier-dma1", "harrier-dma0"), "used twice");
        expect_err(&good.replace("harrier-out1", "harrier-in1"), "used twice");
        expect_err(
            &good.replace("version = 65536", "version = 131072"),
            "major 2",
        );
        expect_err(
            &good.replace("part =", "colour = \"red\"\npart ="),
            "colour",
        );
        expect_err(
            &good.replace("core_uio = \"harrier-core0\"\n", ""),
            "core_uio",
        );
        expect_err(
            "format = 1\ndesign = \"x\"\npart = \"p\"\nbitstream = \"b\"\npl_clock_hz = 1\ncore = []\n",
            "no [[core]]",
        );
    }

    #[test]
    fn load_names_the_file() {
        let e = Manifest::load("/nonexistent/harrier.toml").unwrap_err();
        assert!(e.to_string().contains("/nonexistent/harrier.toml"), "{e}");
    }
}
