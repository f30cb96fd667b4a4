//! Small helpers shared by the tests.
#![allow(dead_code)]

use std::fs;
use std::path::{Path, PathBuf};
use std::time::Duration;

use harrier_driver::{Board, Core, CoreOptions, DeviceModel, Manifest};
use harrier_sim::Config;

/// Bright squares on a dark field, shifted by `seed`: a few corners each.
pub fn squares(w: u32, h: u32, seed: u32) -> Vec<u8> {
    let (w, h) = (w as usize, h as usize);
    let mut p = vec![12u8; w * h];
    let s = seed as usize % 7;
    for (x0, y0, side) in [(12 + s, 12, 20), (w / 2 + s, h / 3, 14)] {
        for y in y0..(y0 + side).min(h) {
            for x in x0..(x0 + side).min(w) {
                p[y * w + x] = 200;
            }
        }
    }
    p
}

/// Short timeouts so that fault tests stay fast.
pub fn fast() -> CoreOptions {
    CoreOptions {
        timeout: Duration::from_millis(40),
        reset_timeout: Duration::from_millis(20),
        ..CoreOptions::default()
    }
}

/// One configured core on a fresh model.
pub fn one_core(opts: CoreOptions, cfg: &Config) -> (Core, DeviceModel) {
    let (mut board, model) = Board::open_model_with(1, opts).unwrap();
    let mut core = board.take_core(0).unwrap();
    core.configure(cfg).unwrap();
    (core, model)
}

/// A fake sysfs tree and `/dev` in a temporary folder, as a Zynq with the harrier
/// overlay loaded shows them; the device files are plain files.
pub struct FakeSys {
    pub dir: tempfile::TempDir,
}

impl FakeSys {
    pub fn new() -> FakeSys {
        let dir = tempfile::tempdir().unwrap();
        fs::create_dir_all(dir.path().join("sys")).unwrap();
        fs::create_dir_all(dir.path().join("dev")).unwrap();
        fs::create_dir_all(dir.path().join("firmware")).unwrap();
        FakeSys { dir }
    }

    pub fn sys(&self) -> PathBuf {
        self.dir.path().join("sys")
    }

    pub fn dev(&self) -> PathBuf {
        self.dir.path().join("dev")
    }

    pub fn firmware(&self) -> PathBuf {
        self.dir.path().join("firmware")
    }

    fn write(path: &Path, s: &str) {
        fs::create_dir_all(path.parent().unwrap()).unwrap();
        fs::write(path, s).unwrap();
    }

    /// `uioN` named `name`, one map of `size` bytes at `addr`, and its device file.
    pub fn add_uio(&self, n: u32, name: &str, addr: u64, size: usize) -> PathBuf {
        let d = self.sys().join(format!("class/uio/uio{n}"));
        Self::write(&d.join("name"), &format!("{name}\n"));
        Self::write(&d.join("maps/map0/addr"), &format!("{addr:#010x}\n"));
        Self::write(&d.join("maps/map0/size"), &format!("{size:#x}\n"));
        Self::write(&d.join("maps/map0/offset"), "0x0\n");
        let dev = self.dev().join(format!("uio{n}"));
        let f = fs::File::create(&dev).unwrap();
        f.set_len(size.max(4096) as u64).unwrap();
        dev
    }

    /// `uioN` as `uio_pdrv_genirq` (Linux 5.x and later) shows a `reg` at `start` of
    /// `len` bytes: `addr` the page below, `offset` the place in the page, `size` rounded
    /// up to whole pages from the page start.
    pub fn add_uio_reg(&self, n: u32, name: &str, start: u64, len: usize) -> PathBuf {
        let (addr, offs) = (start & !0xFFF, start & 0xFFF);
        let size = (offs as usize + len).div_ceil(0x1000) * 0x1000;
        let dev = self.add_uio(n, name, addr, size);
        let d = self.sys().join(format!("class/uio/uio{n}"));
        Self::write(&d.join("maps/map0/offset"), &format!("{offs:#x}\n"));
        dev
    }

    /// The PL clock as the clock framework's debugfs shows it.
    pub fn set_clock(&self, rate_hz: u64, enable_count: u32) -> PathBuf {
        let d = self.sys().join("kernel/debug/clk/fclk0");
        Self::write(&d.join("clk_rate"), &format!("{rate_hz}\n"));
        Self::write(&d.join("clk_enable_count"), &format!("{enable_count}\n"));
        d
    }

    /// A u-dma-buf buffer and its device file.
    pub fn add_udmabuf(&self, name: &str, phys: u64, size: usize, coherent: bool) -> PathBuf {
        let d = self.sys().join(format!("class/u-dma-buf/{name}"));
        Self::write(&d.join("phys_addr"), &format!("0x{phys:08x}\n"));
        Self::write(&d.join("size"), &format!("{size}\n"));
        Self::write(
            &d.join("dma_coherent"),
            if coherent { "1\n" } else { "0\n" },
        );
        for a in [
            "sync_offset",
            "sync_size",
            "sync_direction",
            "sync_for_cpu",
            "sync_for_device",
            "sync_mode",
        ] {
            Self::write(&d.join(a), "0\n");
        }
        let dev = self.dev().join(name);
        let f = fs::File::create(&dev).unwrap();
        f.set_len(size as u64).unwrap();
        d
    }

    /// An FPGA manager in `state`.
    pub fn add_fpga_manager(&self, state: &str) -> PathBuf {
        let d = self.sys().join("class/fpga_manager/fpga0");
        Self::write(&d.join("flags"), "1\n");
        Self::write(&d.join("firmware"), "\n");
        Self::write(&d.join("state"), &format!("{state}\n"));
        d
    }

    /// Every device of a manifest, with small buffers of the manifest's sizes.
    pub fn add_manifest(&self, m: &Manifest) {
        let mut n = 0;
        let mut phys = 0x1000_0000u64;
        for c in &m.cores {
            self.add_uio(n, &c.core_uio, c.core_base, 0x1000);
            self.add_uio(n + 1, &c.dma_uio, c.dma_base, 0x1_0000);
            n += 2;
            for (b, size) in [
                (&c.input_buffer, c.input_bytes),
                (&c.output_buffer, c.output_bytes),
            ] {
                self.add_udmabuf(b, phys, size, false);
                phys += size as u64;
            }
        }
        self.add_fpga_manager("operating");
        self.set_clock(m.pl_clock_hz, 1);
    }
}

pub fn read(path: impl AsRef<Path>) -> String {
    fs::read_to_string(path).unwrap().trim().to_string()
}

/// A fake configfs with the kernel's rules, over a temporary folder: `mkdir` of an
/// overlay item makes its `status` (and an empty `dtbo`); a `dtbo` is taken once (a
/// second write is EPERM, as dtbocfg and linux-xlnx's of_configfs refuse it) and applies
/// the overlay (linux-xlnx) or waits for `status` = 1 (dtbocfg); `rmdir` removes the
/// item with its attributes and unapplies it.
pub struct FakeConfigfs {
    /// dtbocfg's flavour (status 0/1) instead of linux-xlnx's (applied/unapplied).
    pub dtbocfg: bool,
    /// Overlays applied now, by directory.
    pub applied: std::sync::Mutex<Vec<PathBuf>>,
}

impl FakeConfigfs {
    pub fn new(dtbocfg: bool) -> Self {
        FakeConfigfs {
            dtbocfg,
            applied: std::sync::Mutex::new(Vec::new()),
        }
    }

    fn status_text(&self, applied: bool) -> &'static str {
        match (self.dtbocfg, applied) {
            (true, true) => "1\n",
            (true, false) => "0\n",
            (false, true) => "applied\n",
            (false, false) => "unapplied\n",
        }
    }

    pub fn applied_count(&self) -> usize {
        self.applied.lock().unwrap().len()
    }
}

impl harrier_driver::fpga::OverlayFs for FakeConfigfs {
    fn mkdir(&self, path: &Path) -> std::io::Result<()> {
        fs::create_dir(path)?;
        fs::write(path.join("dtbo"), b"")?;
        fs::write(path.join("status"), self.status_text(false))
    }
    fn rmdir(&self, path: &Path) -> std::io::Result<()> {
        self.applied.lock().unwrap().retain(|p| p != path);
        fs::remove_dir_all(path)
    }
    fn read(&self, path: &Path) -> std::io::Result<Vec<u8>> {
        fs::read(path)
    }
    fn write(&self, path: &Path, data: &[u8]) -> std::io::Result<()> {
        let dir = path.parent().unwrap().to_path_buf();
        let eperm = || std::io::Error::from(std::io::ErrorKind::PermissionDenied);
        match path.file_name().and_then(|n| n.to_str()) {
            Some("dtbo") => {
                if !fs::read(path)?.is_empty() {
                    return Err(eperm());
                }
                fs::write(path, data)?;
                if !self.dtbocfg {
                    self.applied.lock().unwrap().push(dir);
                    fs::write(path.with_file_name("status"), self.status_text(true))?;
                }
                Ok(())
            }
            Some("status") if self.dtbocfg => {
                if data.trim_ascii() == b"1" && !fs::read(dir.join("dtbo"))?.is_empty() {
                    self.applied.lock().unwrap().push(dir);
                    fs::write(path, self.status_text(true))?;
                }
                Ok(())
            }
            _ => Err(eperm()),
        }
    }
    fn is_dir(&self, path: &Path) -> bool {
        path.is_dir()
    }
}
