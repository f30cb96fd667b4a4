//! The OS layer against a fake sysfs tree and device files in a temporary folder.

use std::fs::OpenOptions;
use std::io::Write;
use std::time::{Duration, Instant};

use harrier_driver::os::{udmabuf, uio, CacheMode, LinuxPlatform, SyncPath, UdmaBuf, UioIrq};
use harrier_driver::{Board, DmaMemory, DriverError, Interrupt, Manifest, Platform};

use crate::helpers::*;

#[test]
fn uio_devices_are_found_by_name() {
    let fs = FakeSys::new();
    fs.add_uio(3, "harrier-core0", 0x43C0_0000, 0x1000);
    fs.add_uio(10, "harrier-dma0", 0x4040_0000, 0x1_0000);
    fs.add_uio(1, "something-else", 0x4100_0000, 0x1000);
    let all = uio::list(&fs.sys()).unwrap();
    assert_eq!(all.iter().map(|u| u.number).collect::<Vec<_>>(), [1, 3, 10]);
    let dma = uio::find(&fs.sys(), "harrier-dma0").unwrap();
    assert_eq!(dma.number, 10);
    assert_eq!(dma.maps[0].addr, 0x4040_0000);
    assert_eq!(dma.maps[0].size, 0x1_0000);
    match uio::find(&fs.sys(), "harrier-core9") {
        Err(DriverError::NotFound { name, root, .. }) => {
            assert_eq!(name, "harrier-core9");
            assert!(root.ends_with("class/uio"));
        }
        other => panic!("{other:?}"),
    }
    // No UIO class at all (not a Zynq): a clear error naming the path.
    let empty = FakeSys::new();
    let e = uio::find(&empty.sys(), "x").unwrap_err();
    assert!(e.to_string().contains("class/uio"), "{e}");
}

#[test]
fn a_uio_window_maps_registers_owns_the_device_and_unmaps_on_drop() {
    let fs = FakeSys::new();
    let dev = fs.add_uio(0, "harrier-core0", 0x43C0_0000, 0x1000);
    let p = LinuxPlatform::with_roots(fs.sys(), fs.dev());
    let h = p.open_uio("harrier-core0").unwrap();
    assert_eq!(h.regs.size(), 0x1000);
    h.regs.write32(0x10, 0xA5A5_0001);
    h.regs.write32(0xFFC, 0x1234_5678);
    assert_eq!(h.regs.read32(0x10), 0xA5A5_0001);
    // A second opener gets Busy, not a shared device.
    assert!(matches!(
        p.open_uio("harrier-core0"),
        Err(DriverError::Busy { .. })
    ));
    drop(h);
    // The writes went through the mapping to the "device".
    let bytes = std::fs::read(&dev).unwrap();
    assert_eq!(&bytes[0x10..0x14], &0xA5A5_0001u32.to_ne_bytes());
    assert_eq!(&bytes[0xFFC..0x1000], &0x1234_5678u32.to_ne_bytes());
    // Dropped: unmapped and unlocked, so it opens again.
    let h = p.open_uio("harrier-core0").unwrap();
    assert_eq!(h.regs.read32(0x10), 0xA5A5_0001);
}

#[test]
#[should_panic(expected = "outside")]
fn a_register_access_outside_the_window_is_a_bug_not_memory_corruption() {
    let fs = FakeSys::new();
    fs.add_uio(0, "harrier-core0", 0x43C0_0000, 0x1000);
    let p = LinuxPlatform::with_roots(fs.sys(), fs.dev());
    let h = p.open_uio("harrier-core0").unwrap();
    h.regs.read32(0x1000);
}

#[test]
fn uio_interrupts_wait_with_a_timeout_and_re_enable() {
    let fs = FakeSys::new();
    let fifo = fs.dev().join("uio7");
    nix::unistd::mkfifo(&fifo, nix::sys::stat::Mode::S_IRWXU).unwrap();
    let f = OpenOptions::new()
        .read(true)
        .write(true)
        .open(&fifo)
        .unwrap();
    let mut irq = UioIrq::from_file(f, &fifo);
    // Nothing pending: a timeout, on time.
    let t0 = Instant::now();
    assert_eq!(irq.wait(Duration::from_millis(30)).unwrap(), None);
    let took = t0.elapsed();
    assert!(
        took >= Duration::from_millis(25) && took < Duration::from_secs(3),
        "{took:?}"
    );
    assert_eq!(irq.wait(Duration::ZERO).unwrap(), None);
    // enable() writes a 4-byte 1; on a FIFO it comes straight back as the next read.
    irq.enable().unwrap();
    assert_eq!(irq.wait(Duration::from_millis(100)).unwrap(), Some(1));
    // The kernel's event count, 4 bytes native-endian.
    let mut w = OpenOptions::new().write(true).open(&fifo).unwrap();
    w.write_all(&42u32.to_ne_bytes()).unwrap();
    assert_eq!(irq.wait(Duration::from_millis(100)).unwrap(), Some(42));
    assert_eq!(irq.count(), Some(42));
}

#[test]
fn u_dma_buf_buffers_map_and_sync_through_sysfs() {
    let fs = FakeSys::new();
    let sys = fs.add_udmabuf("harrier-in0", 0x3F00_0000, 1 << 16, false);
    let info = udmabuf::find(&fs.sys(), "harrier-in0").unwrap();
    assert_eq!(info.phys_addr, 0x3F00_0000);
    assert_eq!(info.size, 1 << 16);
    assert!(!info.coherent);
    let mut b = UdmaBuf::open(info.clone(), &fs.dev(), CacheMode::Cached).unwrap();
    b.write(100, b"harrier").unwrap();
    let mut out = [0u8; 7];
    b.read(100, &mut out).unwrap();
    assert_eq!(&out, b"harrier");
    assert!(matches!(
        b.write((1 << 16) - 2, b"abc"),
        Err(DriverError::BufferTooSmall { .. })
    ));
    assert_eq!(b.sync_path(), SyncPath::Ioctl, "the ioctl is tried first");
    b.sync_for_device(64, 4096, harrier_driver::Direction::ToDevice)
        .unwrap();
    // A plain file refuses the ioctl (ENOTTY; qemu-user: ENOSYS): sysfs takes over.
    assert_eq!(b.sync_path(), SyncPath::Sysfs);
    assert_eq!(read(sys.join("sync_offset")), "64");
    assert_eq!(read(sys.join("sync_size")), "4096");
    assert_eq!(read(sys.join("sync_direction")), "1");
    assert_eq!(read(sys.join("sync_for_device")), "1");
    b.sync_for_cpu(0, 512).unwrap();
    assert_eq!(read(sys.join("sync_direction")), "2");
    assert_eq!(read(sys.join("sync_for_cpu")), "1");
    // Owned once.
    assert!(matches!(
        UdmaBuf::open(info.clone(), &fs.dev(), CacheMode::Cached),
        Err(DriverError::Busy { .. })
    ));
    drop(b);
    // The uncached fallback (O_SYNC) needs no sync.
    std::fs::write(sys.join("sync_for_cpu"), "0").unwrap();
    let mut u = UdmaBuf::open(info, &fs.dev(), CacheMode::Uncached).unwrap();
    u.sync_for_cpu(0, 512).unwrap();
    assert_eq!(read(sys.join("sync_for_cpu")), "0");
    let mut out = [0u8; 7];
    u.read(100, &mut out).unwrap();
    assert_eq!(&out, b"harrier", "same memory through the uncached mapping");
}

#[test]
fn the_sync_ioctl_argument_is_packed_as_u_dma_buf_wants() {
    // offset in 63:32, size in 31:4 (16-byte granules, rounded up), direction in 3:2, bit 0.
    assert_eq!(udmabuf::sync_arg(0, 4096, 1), 0x1000 | (1 << 2) | 1);
    assert_eq!(
        udmabuf::sync_arg(0x40, 17, 2),
        (0x40 << 32) | 32 | (2 << 2) | 1
    );
}

#[test]
fn a_coherent_buffer_skips_cache_maintenance() {
    let fs = FakeSys::new();
    let sys = fs.add_udmabuf("harrier-out0", 0x3F10_0000, 4096, true);
    let info = udmabuf::find(&fs.sys(), "harrier-out0").unwrap();
    assert!(info.coherent);
    let mut b = UdmaBuf::open(info, &fs.dev(), CacheMode::Cached).unwrap();
    b.sync_for_cpu(0, 4096).unwrap();
    assert_eq!(read(sys.join("sync_for_cpu")), "0");
}

#[test]
fn the_board_opens_through_the_os_layer_and_checks_identity() {
    let fs = FakeSys::new();
    let m = Manifest::model(2);
    fs.add_manifest(&m);
    let p = LinuxPlatform::with_roots(fs.sys(), fs.dev());
    // The fake core's registers read 0: not the manifest's identity.
    match Board::open(&m, &p) {
        Err(DriverError::Identity {
            register: "ID",
            found: 0,
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
    // Give core 0 the right identity; the DMA's soft reset never clears in a plain file,
    // so opening stops there, with a timeout that names it.
    let core0 = fs.dev().join("uio0");
    let mut regs = std::fs::read(&core0).unwrap();
    for (off, v) in [
        (0x00, harrier_sim::regs::ID_VALUE),
        (0x04, harrier_sim::regs::VERSION_VALUE),
        (0x08, m.cores[0].caps.unwrap()),
        (0x0C, harrier_sim::regs::MAX_SIZE_VALUE),
    ] {
        regs[off..off + 4].copy_from_slice(&v.to_ne_bytes());
    }
    std::fs::write(&core0, &regs).unwrap();
    match Board::open(&m, &p) {
        Err(DriverError::Poisoned { cause, .. }) => {
            assert!(cause.contains("soft reset"), "{cause}")
        }
        other => panic!("{other:?}"),
    }
    // Nothing was left open: every device opens again.
    for c in &m.cores {
        p.open_uio(&c.core_uio).unwrap();
        p.open_uio(&c.dma_uio).unwrap();
        p.open_buffer(&c.input_buffer).unwrap();
    }
    // A missing buffer is a NotFound naming it.
    std::fs::remove_dir_all(fs.sys().join("class/u-dma-buf/harrier-out1")).unwrap();
    match p.open_buffer("harrier-out1") {
        Err(DriverError::NotFound { name, .. }) => assert_eq!(name, "harrier-out1"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn permission_errors_say_how_to_fix_them() {
    let e = DriverError::io(
        "/dev/uio0",
        std::io::Error::from(std::io::ErrorKind::PermissionDenied),
    );
    assert!(matches!(e, DriverError::PermissionDenied { .. }));
    let s = e.to_string();
    assert!(s.contains("/dev/uio0") && s.contains("root"), "{s}");
}
