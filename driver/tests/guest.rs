//! The driver's OS layer on a real kernel: run inside the emulated Zynq by
//! `bitstreams/qemu/run.sh` (ignored elsewhere: they need the devices the boot overlay
//! creates). There the UIO register windows are reserved DDR that QEMU preloads with each
//! core's ID, VERSION and CAPS, so every access goes through a real `mmap` of `/dev/uioN`;
//! `harrier-test-gicd` is the GIC distributor mapped through UIO, to raise the cores'
//! interrupt lines by software. The manifest is `$HARRIER_GUEST_MANIFEST`.

use std::fs::OpenOptions;
use std::io::Write;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

use harrier_driver::harris::HarrisCore;
use harrier_driver::os::{udmabuf, uio};
use harrier_driver::{Direction, DriverError, LinuxPlatform, Manifest, Platform, UioHandle};
use harrier_sim::regs::offset;

fn manifest() -> Manifest {
    let path = std::env::var("HARRIER_GUEST_MANIFEST").expect("HARRIER_GUEST_MANIFEST");
    Manifest::load(&path).expect("manifest")
}

fn dev_of(name: &str) -> String {
    let info = uio::find(Path::new("/sys"), name).expect("UIO device");
    format!("/dev/uio{}", info.number)
}

/// Identity through the real mapping, a read-write register written and read back, and a
/// wrong expected ID refused (so the check reads the window, not the manifest).
#[test]
#[ignore = "needs the emulated Zynq: bitstreams/qemu/run.sh"]
fn identity_and_registers_through_uio_mmap() {
    let m = manifest();
    let p = LinuxPlatform::default();
    for c in &m.cores {
        let UioHandle { regs, irq } = p.open_uio(&c.core_uio).expect("open core UIO");
        drop(irq);
        let core = HarrisCore::new(&c.name, regs, c.id, c.version, c.caps).expect("identity");
        assert_eq!(core.identity().id, c.id);
        for v in [0x0000_1234, 0x00ab_cdef, 0] {
            core.regs().write(offset::THRESHOLD, v);
            assert_eq!(
                core.regs().read(offset::THRESHOLD),
                v,
                "{}: THRESHOLD",
                c.name
            );
        }
        drop(core);
        let h = p.open_uio(&c.core_uio).expect("reopen core UIO");
        match HarrisCore::new(&c.name, h.regs, c.id ^ 1, c.version, c.caps) {
            Err(DriverError::Identity { register, .. }) => assert_eq!(register, "ID"),
            other => panic!("{}: a wrong ID was accepted: {other:?}", c.name),
        }
    }
}

/// One process holds a device; another (this test binary again, as a child) cannot take
/// it and gets `Busy`, and takes it once the first lets go; the other way round too.
#[test]
#[ignore = "needs the emulated Zynq: bitstreams/qemu/run.sh"]
fn flock_excludes_a_second_process() {
    let m = manifest();
    let p = LinuxPlatform::default();
    let name = &m.cores[0].core_uio;
    // The child: "try" opens and reports (0 opened, 3 Busy); "hold" keeps it for 3 s.
    if let Ok(role) = std::env::var("HARRIER_GUEST_FLOCK_CHILD") {
        let mut r = p.open_uio(name);
        if role == "hold" {
            // The parent's own probing opens may hold it for a moment: retry a while.
            for _ in 0..100 {
                if r.is_ok() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(20));
                r = p.open_uio(name);
            }
            r.as_ref().expect("child: open");
            std::thread::sleep(Duration::from_secs(3));
        }
        std::process::exit(match r {
            Ok(_) => 0,
            Err(DriverError::Busy { .. }) => 3,
            Err(e) => panic!("child: {e}"),
        });
    }
    let child = |role: &str| {
        Command::new(std::env::current_exe().expect("current_exe"))
            .args(["--ignored", "--exact", "flock_excludes_a_second_process"])
            .env("HARRIER_GUEST_FLOCK_CHILD", role)
            .spawn()
            .expect("child")
    };
    let code = |mut c: std::process::Child| c.wait().expect("child").code();
    let h = p.open_uio(name).expect("open");
    assert_eq!(
        code(child("try")),
        Some(3),
        "a second process opened {name} while this one held it"
    );
    drop(h);
    assert_eq!(
        code(child("try")),
        Some(0),
        "{name} still held after the driver closed it"
    );
    let holder = child("hold");
    let t0 = std::time::Instant::now();
    // Until the child holds it (it exits after 3 s), a Busy must come.
    let mut busy = false;
    while t0.elapsed() < Duration::from_millis(2500) && !busy {
        match p.open_uio(name) {
            Err(DriverError::Busy { .. }) => busy = true,
            Ok(h) => drop(h),
            Err(e) => panic!("{e}"),
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(code(holder), Some(0));
    assert!(
        busy,
        "the driver never saw {name} as Busy while another process held it"
    );
}

/// The interrupt path: enable and disable writes accepted by uio_pdrv_genirq, a wait with
/// nothing pending times out, and a line raised at the GIC (pending set by software)
/// wakes the wait with the kernel's event count, the count /proc/interrupts shows.
#[test]
#[ignore = "needs the emulated Zynq: bitstreams/qemu/run.sh"]
fn interrupts_enable_disable_poll_and_delivery() {
    let m = manifest();
    let p = LinuxPlatform::default();
    let gicd = p
        .open_uio("harrier-test-gicd")
        .expect("GIC distributor UIO");
    for c in &m.cores {
        for (name, gic) in [(&c.core_uio, c.core_irq), (&c.dma_uio, c.dma_irq)] {
            let mut h = p.open_uio(name).expect("open");
            h.irq.enable().expect("enable");
            assert_eq!(
                h.irq.wait(Duration::from_millis(30)).expect("wait"),
                None,
                "{name}: an event from nowhere"
            );
            // Disable (write 0), as the driver's Drop does, then enable again.
            let mut f = OpenOptions::new()
                .write(true)
                .open(dev_of(name))
                .expect("open dev");
            f.write_all(&0u32.to_ne_bytes()).expect("disable");
            h.irq.enable().expect("enable again");
            let before = proc_interrupts(name);
            let (reg, bit) = (0x200 + 4 * (gic as usize / 32), gic % 32);
            gicd.regs.write32(reg, 1 << bit); // GICD_ISPENDRn: set pending
            let n = h
                .irq
                .wait(Duration::from_secs(5))
                .expect("wait")
                .unwrap_or_else(|| panic!("{name}: GIC {gic} raised, no event within 5 s"));
            assert!(n >= 1, "{name}: event count {n}");
            let after = proc_interrupts(name);
            assert!(
                after > before,
                "{name}: /proc/interrupts count {before} -> {after}"
            );
        }
    }
}

/// The line of /proc/interrupts for this device: its total count.
fn proc_interrupts(name: &str) -> u64 {
    let text = std::fs::read_to_string("/proc/interrupts").expect("/proc/interrupts");
    let line = text
        .lines()
        .find(|l| l.split_whitespace().last() == Some(name))
        .unwrap_or_else(|| panic!("{name} not in /proc/interrupts:\n{text}"));
    // "NN:  c0 [c1 ...]  GIC-0  62 Level  name": the per-CPU counts follow the colon.
    line.split(':')
        .nth(1)
        .unwrap()
        .split_whitespace()
        .map_while(|w| w.parse::<u64>().ok())
        .sum()
}

/// u-dma-buf: the buffers the manifest names, their sysfs description, a pattern written,
/// synced for the device and back (the real ioctls), and read back.
#[test]
#[ignore = "needs the emulated Zynq: bitstreams/qemu/run.sh"]
fn udmabuf_buffers_and_sync() {
    let m = manifest();
    let p = LinuxPlatform::default();
    for c in &m.cores {
        for (name, bytes) in [
            (&c.input_buffer, c.input_bytes),
            (&c.output_buffer, c.output_bytes),
        ] {
            let info = udmabuf::find(Path::new("/sys"), name).expect("sysfs");
            assert!(
                info.size >= bytes && info.phys_addr != 0,
                "{name}: {info:?}"
            );
            let mut b = p.open_buffer(name).expect("open buffer");
            assert_eq!(b.phys_addr(), info.phys_addr);
            let pattern: Vec<u8> = (0..bytes).map(|i| (i * 7 + i / 4096) as u8).collect();
            b.write(0, &pattern).expect("write");
            b.sync_for_device(0, bytes, Direction::ToDevice)
                .expect("sync for device (to device)");
            b.sync_for_device(0, bytes, Direction::FromDevice)
                .expect("sync for device (from device)");
            b.sync_for_cpu(0, bytes).expect("sync for cpu");
            let mut back = vec![0u8; bytes];
            b.read(0, &mut back).expect("read");
            assert!(back == pattern, "{name}: read back differs");
            assert!(
                b.write(info.size - 1, &[0, 0]).is_err(),
                "{name}: write past the end accepted"
            );
        }
    }
}

/// The kernel's FCLK0 rounding against the model (`harrier_driver::fclk`): each request
/// written to fclkcfg's `rate` (clk_round_rate + clk_set_rate on FCLK0), the rate the
/// kernel chose read back and compared with the model's prediction from the IO PLL's
/// rate (debugfs). The original rate is restored.
#[test]
#[ignore = "needs the emulated Zynq with fclkcfg loaded: bitstreams/qemu/run.sh"]
fn fclk_rates_the_kernel_chose_are_the_models() {
    use harrier_driver::fclk;
    let read = |p: &str| std::fs::read_to_string(p).unwrap().trim().to_string();
    let mut clk = "fclk0".to_string();
    while !clk.ends_with("pll") {
        clk = read(&format!("/sys/kernel/debug/clk/{clk}/clk_parent"));
    }
    let pll: u64 = read(&format!("/sys/kernel/debug/clk/{clk}/clk_rate"))
        .parse()
        .unwrap();
    let rate = "/sys/class/fclkcfg/fclk0/rate";
    let original = read(rate);
    let requests = [
        166_666_667,
        166_666_666,
        pll.div_ceil(6),
        pll.div_ceil(6) - 1,
        pll / 7,
        100_000_000,
        50_000_000,
        10_000_000,
        1_000_000,
        200_000,
        pll,
        2 * pll,
    ];
    let mut seen = Vec::new();
    for req in requests {
        std::fs::write(rate, req.to_string()).unwrap();
        let got: u64 = read(rate).parse().unwrap();
        let want = fclk::kernel_rate(pll, req);
        println!("{clk} {pll} Hz, asked {req}: kernel {got}, model {want}");
        seen.push((req, got, want));
    }
    std::fs::write(rate, &original).unwrap();
    assert_eq!(read(rate), original);
    let wrong: Vec<_> = seen.iter().filter(|(_, got, want)| got != want).collect();
    assert!(wrong.is_empty(), "{clk} at {pll} Hz: {wrong:?}");
    println!(
        "fclk model: {} requests, every rate as predicted",
        seen.len()
    );
}

/// `harrier probe`'s library call on the real kernel, as whichever user runs it (the
/// guest runs it as root and, through `su`, as the unprivileged `harrier`): everything the
/// manifest needs present and usable, FCLK0 read without debugfs when fclkcfg is loaded.
#[test]
#[ignore = "needs the emulated Zynq: bitstreams/qemu/run.sh"]
fn probe_reports_everything_the_manifest_needs() {
    let m = manifest();
    let r = harrier_driver::probe::probe(Path::new("/sys"), Path::new("/dev"), Some(&m));
    println!("{r}");
    assert!(r.is_complete(), "{r}");
}

/// `Core::open` (what the fpga backend does for each core) on the real kernel, as whichever
/// user runs it (the guest runs it through `su` as the unprivileged `harrier`): the PL check
/// (FCLK0 from fclkcfg), the UIO and u-dma-buf devices, the identity, the DMA reset and
/// start. core0's DMA window is in QEMU's NOR flash window there (reads 0, writes ignored),
/// so its reset bit reads back clear as a real engine's does.
#[test]
#[ignore = "needs the emulated Zynq: bitstreams/qemu/run.sh"]
fn core_opens_as_this_user() {
    let m = manifest();
    let p = LinuxPlatform::default();
    let core = harrier_driver::Core::open(&m.cores[0], &p, harrier_driver::CoreOptions::default())
        .expect("Core::open");
    let uid = std::fs::read_to_string("/proc/self/status").unwrap();
    let uid = uid
        .lines()
        .find(|l| l.starts_with("Uid:"))
        .unwrap()
        .to_string();
    println!("Core::open {} as {uid}: ok", core.name());
}
