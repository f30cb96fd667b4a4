//! `harrier selftest --board` (driver/src/first_board.rs): a passing board on a fake sysfs
//! tree (steps 1 to 3) and the device model (steps 4 and 5), then each step's failure mode
//! with its message, and the steps after it skipped.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use harrier_driver::first_board::{self, Env, Report, Status, Uname, HARRIER_CFG};
use harrier_driver::model::{FrameEngine, SimCore, SimEngine};
use harrier_driver::os::PlPaths;
use harrier_driver::{
    DeviceModel, DmaMemory, Fault, Manifest, Platform, RegisterWindow, Result, UioHandle,
};
use harrier_sim::model::FrameOutput;
use harrier_sim::Config;

use crate::helpers::{fast, FakeSys};

const RELEASE: &str = "6.1.0-harrier-test";
const CMDLINE: &str =
    "console=ttyPS0,115200 root=/dev/mmcblk0p2 uio_pdrv_genirq.of_id=generic-uio cma=64M";

/// A board that passes: the manifest's devices, FCLK0 at its rate, the FPGA manager
/// operating, harrier.cfg in /boot/config-<release>, the boot arguments, 64 MiB of CMA.
struct Fake {
    sys: FakeSys,
    m: Manifest,
}

impl Fake {
    fn new() -> Fake {
        let m = Manifest::model(5);
        let sys = FakeSys::new();
        sys.add_manifest(&m);
        let f = Fake { sys, m };
        f.write("proc/cmdline", &format!("{CMDLINE}\n"));
        f.write(
            "proc/meminfo",
            "MemTotal:         505264 kB\nCmaTotal:          65536 kB\nCmaFree:           20000 kB\n",
        );
        f.write(&format!("boot/config-{RELEASE}"), HARRIER_CFG);
        fs::create_dir_all(f.sys.sys().join("bus/platform/drivers/uio_pdrv_genirq")).unwrap();
        f
    }

    fn root(&self) -> &Path {
        self.sys.dir.path()
    }

    fn write(&self, rel: &str, text: &str) {
        let p = self.root().join(rel);
        fs::create_dir_all(p.parent().unwrap()).unwrap();
        fs::write(p, text).unwrap();
    }

    fn env(&self) -> Env {
        Env {
            sysfs_root: self.sys.sys(),
            dev_root: self.sys.dev(),
            proc_root: self.root().join("proc"),
            boot_dir: self.root().join("boot"),
            kernel_config: None,
            pl: PlPaths::under(&self.sys.sys()),
            configfs: self.sys.sys().join("kernel/config"),
            options: fast(),
            uname: Uname {
                sysname: "Linux".into(),
                nodename: "pynq".into(),
                release: RELEASE.into(),
                version: "#1 SMP PREEMPT".into(),
                machine: "armv7l".into(),
            },
        }
    }

    fn run_on(&self, platform: &dyn Platform) -> Report {
        first_board::run(
            &self.env(),
            &self.m,
            "manifest.toml",
            None,
            platform,
            "device-model",
        )
    }

    fn run(&self) -> (Report, DeviceModel) {
        let model = DeviceModel::new(&self.m);
        (self.run_on(&model), model)
    }
}

/// The item named `check` of step `n`.
fn item<'a>(r: &'a Report, n: u32, check: &str) -> &'a first_board::Item {
    r.step(n)
        .items
        .iter()
        .find(|i| i.check == check)
        .unwrap_or_else(|| panic!("no {check:?} in step {n}:\n{r}"))
}

fn assert_skipped(r: &Report, n: u32, because: &str) {
    let s = r.step(n);
    assert_eq!(s.status, Status::Skipped, "{r}");
    assert_eq!(s.skipped.as_deref(), Some(because), "{r}");
    assert!(s.items.is_empty(), "{r}");
    assert!(r.to_string().contains(because));
}

#[test]
fn a_passing_board_passes_every_step_in_order() {
    let f = Fake::new();
    let (r, model) = f.run();
    assert!(r.passed, "{r}");
    assert!(r.failed_steps.is_empty());
    let names: Vec<&str> = r.steps.iter().map(|s| s.name).collect();
    assert_eq!(
        names,
        ["kernel-config", "clock", "devices", "dma-reset", "frame"]
    );
    for s in &r.steps {
        assert_eq!(s.status, Status::Pass, "step {}:\n{r}", s.step);
    }
    // Step 1: every option of harrier.cfg, from /boot/config-<release>.
    assert_eq!(
        r.kernel_config.source.as_deref(),
        Some(
            f.root()
                .join(format!("boot/config-{RELEASE}"))
                .to_str()
                .unwrap()
        )
    );
    assert_eq!(
        r.kernel_config.hits["CONFIG_UIO_PDRV_GENIRQ"].as_deref(),
        Some("y")
    );
    assert_eq!(r.kernel_config.hits["CONFIG_XILINX_DMA"], None);
    assert_eq!(
        item(&r, 1, "CONFIG_FPGA_MGR_ZYNQ_FPGA").status,
        Status::Pass
    );
    assert!(item(&r, 1, "CMA").found.contains("allocated already"));
    // Step 2: the rate and where it came from.
    assert!(item(&r, 2, "FCLK0 source")
        .found
        .contains("read from debugfs"));
    assert!(item(&r, 2, "FCLK0 rate").found.contains("166666666 Hz"));
    // Step 4: both channels' resets, and the engine halted.
    let d = item(&r, 4, "core3 DMA harrier-dma3");
    assert!(
        d.found.contains("reset through MM2S_DMACR")
            && d.found.contains("reset through S2MM_DMACR")
            && d.found.contains("both halted"),
        "{}",
        d.found
    );
    // Step 5: the built-in frame, bit-exact.
    assert!(item(&r, 5, "core4")
        .found
        .contains("record bytes identical"));
    let text = r.to_string();
    assert!(text.ends_with("all steps passed"), "{text}");
    assert!(model.violations().is_empty(), "{:?}", model.violations());
    assert_eq!(
        r.uname.release, RELEASE,
        "the uname the config was looked up by"
    );
}

#[test]
fn step_1_reads_proc_config_gz_and_names_a_missing_option() {
    let f = Fake::new();
    fs::remove_file(f.root().join(format!("boot/config-{RELEASE}"))).unwrap();
    let cfg: String = HARRIER_CFG
        .lines()
        .filter(|l| !l.starts_with("CONFIG_UIO_PDRV_GENIRQ"))
        .map(|l| format!("{l}\n"))
        .collect::<String>()
        + "CONFIG_UIO_DMEM_GENIRQ=y\nCONFIG_CMA_SIZE_MBYTES=16\n";
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    gz.write_all(cfg.as_bytes()).unwrap();
    fs::write(f.root().join("proc/config.gz"), gz.finish().unwrap()).unwrap();
    let (r, _m) = f.run();
    assert!(r
        .kernel_config
        .source
        .as_deref()
        .unwrap()
        .ends_with("proc/config.gz"));
    assert_eq!(r.step(1).status, Status::Fail, "{r}");
    let i = item(&r, 1, "CONFIG_UIO_PDRV_GENIRQ");
    assert_eq!(i.status, Status::Fail);
    assert_eq!(i.found, "CONFIG_UIO_PDRV_GENIRQ is not set");
    let fix = i.fix.as_deref().unwrap();
    assert!(fix.contains("bitstreams/linux/harrier.cfg"), "{fix}");
    assert!(fix.contains("CONFIG_UIO_DMEM_GENIRQ is set"), "{fix}");
    assert_eq!(
        r.kernel_config.hits["CONFIG_CMA_SIZE_MBYTES"].as_deref(),
        Some("16")
    );
    assert_eq!(r.failed_steps, [1]);
    assert!(!r.passed);
    // Steps 2 to 5 need nothing of step 1: they ran.
    assert_eq!(r.step(5).status, Status::Pass, "{r}");
    assert!(r.to_string().ends_with("FAILED: step 1"));
}

#[test]
fn step_1_without_a_kernel_config_is_incomplete_and_looks_at_the_running_kernel() {
    let f = Fake::new();
    fs::remove_file(f.root().join(format!("boot/config-{RELEASE}"))).unwrap();
    let (r, _m) = f.run();
    assert_eq!(r.step(1).status, Status::Incomplete, "{r}");
    let i = item(&r, 1, "kernel config");
    assert_eq!(i.status, Status::Unknown);
    assert!(i.fix.as_deref().unwrap().contains("CONFIG_IKCONFIG_PROC"));
    assert_eq!(r.kernel_config.source, None);
    assert!(r.passed, "nothing failed: {r}");
    assert_eq!(item(&r, 1, "uio_pdrv_genirq").status, Status::Pass);
    // ... and without uio_pdrv_genirq registered, that fails.
    fs::remove_dir(f.sys.sys().join("bus/platform/drivers/uio_pdrv_genirq")).unwrap();
    let (r, _m) = f.run();
    let i = item(&r, 1, "uio_pdrv_genirq");
    assert_eq!(i.status, Status::Fail, "{r}");
    assert!(i
        .fix
        .as_deref()
        .unwrap()
        .contains("CONFIG_UIO_PDRV_GENIRQ=y"));
}

#[test]
fn step_1_without_the_uio_boot_argument_fails() {
    let f = Fake::new();
    f.write("proc/cmdline", "console=ttyPS0,115200 cma=64M\n");
    let (r, _m) = f.run();
    let i = item(&r, 1, "boot arguments");
    assert_eq!(i.status, Status::Fail, "{r}");
    assert!(i.found.contains("no uio_pdrv_genirq.of_id=generic-uio"));
    assert!(i.fix.as_deref().unwrap().contains("bootargs"));
    assert_eq!(r.failed_steps, [1]);
}

#[test]
fn step_1_counts_cma_for_the_buffers_not_yet_allocated() {
    let f = Fake::new();
    fs::remove_dir_all(f.sys.sys().join("class/u-dma-buf")).unwrap();
    // 5 x (4 MiB + 256 KiB) = 22,282,240 bytes: 64 MiB is enough, 16 MiB is not.
    let (r, _m) = f.run();
    let i = item(&r, 1, "CMA");
    assert_eq!(i.status, Status::Pass, "{r}");
    assert!(i.found.contains("buffers need 22282240"), "{}", i.found);
    f.write("proc/meminfo", "MemTotal: 505264 kB\nCmaTotal: 16384 kB\n");
    let (r, _m) = f.run();
    let i = item(&r, 1, "CMA");
    assert_eq!(i.status, Status::Fail, "{r}");
    assert!(
        i.found
            .contains("CmaTotal 16777216 bytes, cma=64M on the command line"),
        "{}",
        i.found
    );
    assert!(i.fix.as_deref().unwrap().contains("cma=64M"));
    f.write("proc/meminfo", "MemTotal: 505264 kB\n");
    let (r, _m) = f.run();
    assert!(item(&r, 1, "CMA").found.contains("no CMA in this kernel"));
}

#[test]
fn step_1_names_xilinx_dma_bound_at_a_manifest_base() {
    let f = Fake::new();
    f.write(
        &format!("boot/config-{RELEASE}"),
        &format!("{HARRIER_CFG}CONFIG_XILINX_DMA=y\n"),
    );
    let drv = f.sys.sys().join("bus/platform/drivers/xilinx-vdma");
    let dev = f.sys.sys().join("bus/platform/devices/40400000.dma");
    fs::create_dir_all(&drv).unwrap();
    fs::create_dir_all(&dev).unwrap();
    std::os::unix::fs::symlink(&drv, dev.join("driver")).unwrap();
    let (r, _m) = f.run();
    let i = item(&r, 1, "kernel drivers at the manifest's bases");
    assert_eq!(i.status, Status::Fail, "{r}");
    assert!(
        i.found.starts_with("CONFIG_XILINX_DMA=y; core0: DMA at 0x40400000: 40400000.dma is bound to the kernel driver xilinx-vdma"),
        "{}",
        i.found
    );
    assert!(i.fix.as_deref().unwrap().contains("/delete-node/"));
    // Built in, but bound to nothing of the manifest's: a pass that says so.
    fs::remove_file(dev.join("driver")).unwrap();
    let (r, _m) = f.run();
    let i = item(&r, 1, "kernel drivers at the manifest's bases");
    assert_eq!(i.status, Status::Pass, "{r}");
    assert!(i
        .found
        .starts_with("CONFIG_XILINX_DMA=y; no driver but uio_pdrv_genirq"));
}

#[test]
fn step_2_an_unprogrammed_pl_skips_the_register_steps_and_touches_nothing() {
    let f = Fake::new();
    f.sys.add_fpga_manager("unknown");
    let (r, model) = f.run();
    let i = item(&r, 2, "FPGA manager");
    assert_eq!(i.status, Status::Fail, "{r}");
    assert!(i.found.contains("state \"unknown\""));
    assert!(i.fix.as_deref().unwrap().contains("harrier load"));
    assert_eq!(r.step(3).status, Status::Pass);
    assert_skipped(&r, 4, "skipped: needs step 2");
    assert_skipped(&r, 5, "skipped: needs step 4");
    for c in 0..5 {
        assert!(
            model.take_log(c).is_empty(),
            "core{c}'s registers were touched"
        );
    }
    assert_eq!(r.failed_steps, [2]);
}

#[test]
fn step_2_checks_the_rate_with_the_kernel_s_rounding_and_the_enable() {
    let f = Fake::new();
    // A 1 GHz IO PLL (PYNQ-Z2) asked 166,666,666 Hz: /7.
    f.sys.set_clock(142_857_143, 1);
    let (r, _m) = f.run();
    let i = item(&r, 2, "FCLK0 rate");
    assert_eq!(i.status, Status::Fail, "{r}");
    assert!(i.found.contains("1000000000 Hz / 7"), "{}", i.found);
    assert!(i.fix.as_deref().unwrap().contains("assigned-clock-rates"));
    assert_skipped(&r, 4, "skipped: needs step 2");
    f.sys.set_clock(166_666_665, 0);
    let (r, _m) = f.run();
    assert_eq!(item(&r, 2, "FCLK0 enabled").status, Status::Fail, "{r}");
    // fclkcfg first, and a board's PLL named on a pass.
    f.sys.set_clock(166_666_665, 1);
    f.write("sys/class/fclkcfg/fclk0/rate", "166666667\n");
    f.write("sys/class/fclkcfg/fclk0/enable", "1\n");
    let (r, _m) = f.run();
    assert!(
        item(&r, 2, "FCLK0 source")
            .found
            .starts_with("read from fclkcfg (166666667 Hz"),
        "{r}"
    );
    let rate = &item(&r, 2, "FCLK0 rate").found;
    assert!(rate.contains("IO PLL of 1000000000 Hz / 6"), "{rate}");
    assert!(r.passed, "{r}");
    // No source at all.
    fs::remove_dir_all(f.sys.sys().join("class/fclkcfg")).unwrap();
    fs::remove_dir_all(f.sys.sys().join("kernel/debug")).unwrap();
    let (r, _m) = f.run();
    let i = item(&r, 2, "FCLK0 source");
    assert_eq!(i.status, Status::Fail, "{r}");
    assert!(i.fix.as_deref().unwrap().contains("install fclkcfg"));
}

#[test]
fn step_3_names_a_missing_buffer_a_missing_uio_device_and_a_small_buffer() {
    let f = Fake::new();
    fs::remove_dir_all(f.sys.sys().join("class/u-dma-buf/harrier-in2")).unwrap();
    fs::remove_dir_all(f.sys.sys().join("class/uio/uio7")).unwrap(); // harrier-dma3
    let (r, _m) = f.run();
    assert_eq!(r.step(3).status, Status::Fail, "{r}");
    let i = item(&r, 3, "core2 devices");
    assert!(
        i.found.ends_with("no u-dma-buf buffer \"harrier-in2\""),
        "{}",
        i.found
    );
    assert!(i.fix.as_deref().unwrap().contains("insmod u-dma-buf.ko"));
    let i = item(&r, 3, "core3 devices");
    assert!(
        i.found.ends_with("no UIO device \"harrier-dma3\""),
        "{}",
        i.found
    );
    assert!(i.fix.as_deref().unwrap().contains("harrier-overlay.dtbo"));
    assert_eq!(item(&r, 3, "core0 devices").status, Status::Pass);
    assert_skipped(&r, 4, "skipped: needs step 3");
    assert_skipped(&r, 5, "skipped: needs step 4");
    // A buffer smaller than the manifest's: an overlay of another build.
    let f = Fake::new();
    f.write("sys/class/u-dma-buf/harrier-out1/size", "4096\n");
    let (r, _m) = f.run();
    let i = r
        .step(3)
        .items
        .iter()
        .find(|i| i.status == Status::Fail)
        .unwrap_or_else(|| panic!("{r}"));
    assert!(
        i.found.contains("harrier-out1 has 4096 bytes"),
        "{}",
        i.found
    );
    assert!(i.fix.as_deref().unwrap().contains("different builds"));
}

#[test]
fn step_3_names_a_device_node_this_user_cannot_open() {
    // (root opens any file whatever its mode, so the check is shown on a missing node.)
    let f = Fake::new();
    fs::remove_file(f.sys.dev().join("uio0")).unwrap();
    let (r, _m) = f.run();
    let i = item(&r, 3, "access");
    assert_eq!(i.status, Status::Fail, "{r}");
    assert!(i.found.contains("uio0"), "{}", i.found);
    assert!(i.fix.as_deref().unwrap().contains("devtmpfs"), "{r}");
    assert_skipped(&r, 4, "skipped: needs step 3");
}

#[test]
fn step_4_a_reset_that_never_finishes_fails_and_skips_the_frame() {
    let f = Fake::new();
    let model = DeviceModel::new(&f.m);
    model.inject(2, Fault::ResetStuck);
    let r = f.run_on(&model);
    assert_eq!(r.step(4).status, Status::Fail, "{r}");
    let i = item(&r, 4, "core2 DMA harrier-dma2");
    assert!(
        i.found
            .contains("the DMA soft reset through MM2S_DMACR to finish"),
        "{}",
        i.found
    );
    assert!(i.fix.as_deref().unwrap().contains("HP port"));
    assert_eq!(item(&r, 4, "core1 DMA harrier-dma1").status, Status::Pass);
    assert_skipped(&r, 5, "skipped: needs step 4");
    assert_eq!(r.failed_steps, [4]);
}

/// A register window that reads 0 and ignores writes (QEMU's NOR flash window, or a
/// wrong address): the reset bit "clears" at once, and Halted never reads 1.
#[derive(Debug)]
struct Zeros;

impl RegisterWindow for Zeros {
    fn name(&self) -> &str {
        "zeros"
    }
    fn size(&self) -> usize {
        0x1_0000
    }
    fn read32(&self, _offset: usize) -> u32 {
        0
    }
    fn write32(&self, _offset: usize, _value: u32) {}
}

struct ZeroDma(DeviceModel);

impl Platform for ZeroDma {
    fn check_pl(&self, hz: u64) -> Result<()> {
        self.0.check_pl(hz)
    }
    fn open_uio(&self, name: &str) -> Result<UioHandle> {
        let h = self.0.open_uio(name)?;
        Ok(if name == "harrier-dma1" {
            UioHandle {
                regs: Box::new(Zeros),
                irq: h.irq,
            }
        } else {
            h
        })
    }
    fn open_buffer(&self, name: &str) -> Result<Box<dyn DmaMemory>> {
        self.0.open_buffer(name)
    }
}

#[test]
fn step_4_a_window_that_is_not_an_axi_dma_is_named() {
    let f = Fake::new();
    let r = f.run_on(&ZeroDma(DeviceModel::new(&f.m)));
    let i = item(&r, 4, "core1 DMA harrier-dma1");
    assert_eq!(i.status, Status::Fail, "{r}");
    assert!(
        i.found
            .contains("MM2S_DMASR 0x00000000, S2MM_DMASR 0x00000000: Halted is clear"),
        "{}",
        i.found
    );
    assert!(i.fix.as_deref().unwrap().contains("dma_base (0x40410000)"));
    assert_skipped(&r, 5, "skipped: needs step 4");
}

/// harrier-sim with one bit of the second corner's sub-pixel dx flipped.
struct OffByOne;

impl FrameEngine for OffByOne {
    fn run(&mut self, stream: &[u8], cfg: &Config, frame: u32) -> FrameOutput {
        let mut out = SimEngine.run(stream, cfg, frame);
        out.corners[1].dx ^= 1;
        out
    }
}

#[test]
fn step_5_a_core_with_other_records_fails_and_is_named() {
    let f = Fake::new();
    let model = DeviceModel::with_cores(&f.m, |i| {
        if i == 1 {
            Box::new(SimCore::new(OffByOne))
        } else {
            Box::new(SimCore::default())
        }
    });
    let r = f.run_on(&model);
    assert_eq!(r.step(4).status, Status::Pass, "{r}");
    let i = item(&r, 5, "core1");
    assert_eq!(i.status, Status::Fail, "{r}");
    assert!(i
        .found
        .contains("records differ from harrier-sim at byte 20"));
    assert!(i.fix.as_deref().unwrap().contains("timing"));
    assert_eq!(item(&r, 5, "core0").status, Status::Pass);
    assert_eq!(r.failed_steps, [5]);
    assert!(r.to_string().ends_with("FAILED: step 5"));
}

#[test]
fn an_explicit_kernel_config_is_read_instead() {
    let f = Fake::new();
    let p: PathBuf = f.root().join("dot-config");
    fs::write(&p, "CONFIG_MODULES=y\n").unwrap();
    let env = Env {
        kernel_config: Some(p.clone()),
        ..f.env()
    };
    let model = DeviceModel::new(&f.m);
    let r = first_board::run(&env, &f.m, "m", None, &model, "device-model");
    assert_eq!(r.kernel_config.tried, [p.display().to_string()]);
    assert_eq!(item(&r, 1, "CONFIG_OF_OVERLAY").status, Status::Fail, "{r}");
    assert_eq!(item(&r, 1, "CONFIG_MODULES").status, Status::Pass);
}
