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
use harrier_driver::{DriverError, LinuxPlatform, Manifest, Platform};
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
        let h = p.open_uio(&c.core_uio).expect("open core UIO");
        let core = HarrisCore::new(&c.name, h.regs, c.id, c.version, c.caps).expect("identity");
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

/// One process holds a device; another (busybox flock) cannot take it, and takes it
/// once the driver lets go. The other way round, the driver reports Busy.
#[test]
#[ignore = "needs the emulated Zynq: bitstreams/qemu/run.sh"]
fn flock_excludes_a_second_process() {
    let m = manifest();
    let p = LinuxPlatform::default();
    let name = &m.cores[0].core_uio;
    let dev = dev_of(name);
    let try_lock = || {
        Command::new("flock")
            .args(["-n", &dev, "true"])
            .status()
            .expect("busybox flock")
            .success()
    };
    let h = p.open_uio(name).expect("open");
    assert!(
        !try_lock(),
        "a second process locked {dev} while the driver held it"
    );
    drop(h);
    assert!(try_lock(), "{dev} still locked after the driver closed it");
    let mut holder = Command::new("flock")
        .args([&dev, "sleep", "3"])
        .spawn()
        .expect("busybox flock");
    std::thread::sleep(Duration::from_millis(500));
    let r = p.open_uio(name);
    holder.wait().expect("flock holder");
    assert!(
        matches!(r, Err(DriverError::Busy { .. })),
        "the driver opened {dev} while another process held it: {r:?}"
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
            b.sync_for_device(0, bytes).expect("sync for device");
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
