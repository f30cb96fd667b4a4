//! Issue 8's faults a first board would hit, each through the fake sysfs tree or the
//! device model: UIO names with a unit address, the PL checked before any register,
//! unrelated UIO devices, unaligned `reg`.

use harrier_driver::os::{uio, LinuxPlatform};
use harrier_driver::probe::probe;
use harrier_driver::{Board, DriverError, Manifest, Platform};

use crate::helpers::*;

#[test]
fn uio_names_match_with_or_without_the_unit_address() {
    // Linux 6.10+: /sys/class/uio/uioN/name reads "<node name>@<unit address>".
    let fs = FakeSys::new();
    fs.add_uio(0, "harrier-core0@43c00000", 0x43C0_0000, 0x1000);
    fs.add_uio(1, "harrier-dma0", 0x4040_0000, 0x1_0000);
    fs.add_uio(2, "harrier-core01@43c10000", 0x43C1_0000, 0x1000);
    assert_eq!(uio::find(&fs.sys(), "harrier-core0").unwrap().number, 0);
    assert_eq!(uio::find(&fs.sys(), "harrier-dma0").unwrap().number, 1);
    // A longer name with the same prefix is another device.
    assert_eq!(uio::find(&fs.sys(), "harrier-core01").unwrap().number, 2);
    assert!(uio::name_matches("harrier-core0@43c00000", "harrier-core0"));
    assert!(!uio::name_matches(
        "harrier-core01@43c10000",
        "harrier-core0"
    ));
    assert!(!uio::name_matches("harrier-core0@", "harrier-core0"));
    assert!(!uio::name_matches("harrier-core0-x", "harrier-core0"));

    // probe finds a whole manifest named the 6.10 way.
    let m = Manifest::model(2);
    let fs = FakeSys::new();
    fs.add_manifest(&m);
    for (n, c) in m.cores.iter().enumerate() {
        for (k, (name, base)) in [(&c.core_uio, c.core_base), (&c.dma_uio, c.dma_base)]
            .into_iter()
            .enumerate()
        {
            let path = fs.sys().join(format!("class/uio/uio{}/name", 2 * n + k));
            std::fs::write(path, format!("{name}@{base:08x}\n")).unwrap();
        }
    }
    let r = probe(&fs.sys(), &fs.dev(), Some(&m));
    assert!(r.is_complete(), "{r}");
    let p = LinuxPlatform::with_roots(fs.sys(), fs.dev());
    p.open_uio("harrier-dma1").unwrap();
}

/// A fake board whose core registers read the right identity (the DMA's reset never
/// clears in a plain file, so a Board::open that reaches the registers ends in a Timeout).
fn fake_board(m: &Manifest) -> FakeSys {
    let fs = FakeSys::new();
    fs.add_manifest(m);
    fs
}

#[test]
fn the_pl_is_checked_before_the_first_register_access() {
    let m = Manifest::model(1);
    // The device model: PL not programmed, then programmed with FCLK0 at 100 MHz (a
    // common boot-image default): no register is touched either time.
    let model = harrier_driver::DeviceModel::new(&m);
    for (state, hz, needle) in [
        ("unknown", m.pl_clock_hz, "state \"unknown\""),
        ("operating", 100_000_000, "100000000 Hz"),
    ] {
        model.set_pl(state, hz);
        match Board::open(&m, &model) {
            Err(e @ DriverError::PlNotReady { .. }) => {
                assert!(e.to_string().contains(needle), "{e}")
            }
            other => panic!("{other:?}"),
        }
        assert!(model.take_log(0).is_empty(), "a register was touched");
        assert!(model.violations().is_empty(), "{:?}", model.violations());
    }
    model.set_pl("operating", 166_666_665); // the clock framework's rounding
    Board::open(&m, &model).unwrap();

    // The OS layer: the FPGA manager's state and debugfs's clk_rate / clk_enable_count.
    let fs = fake_board(&m);
    let p = LinuxPlatform::with_roots(fs.sys(), fs.dev());
    let core_dev = fs.dev().join("uio0");
    let before = std::fs::read(&core_dev).unwrap();
    let cases: [(&str, u64, u32, &str); 4] = [
        ("unknown", m.pl_clock_hz, 1, "harrier load"),
        ("operating", 100_000_000, 1, "assigned-clock-rates"),
        ("operating", m.pl_clock_hz, 0, "clk_enable_count 0"),
        ("operating", m.pl_clock_hz, 1, ""),
    ];
    for (state, hz, count, needle) in cases {
        std::fs::write(fs.sys().join("class/fpga_manager/fpga0/state"), state).unwrap();
        fs.set_clock(hz, count);
        let r = Board::open(&m, &p);
        if needle.is_empty() {
            // Past the PL check: the registers are read (and the fake's identity is 0).
            assert!(matches!(r, Err(DriverError::Identity { .. })), "{r:?}");
        } else {
            match r {
                Err(e @ DriverError::PlNotReady { .. }) => {
                    assert!(e.to_string().contains(needle), "{e}")
                }
                other => panic!("{state} {hz} {count}: {other:?}"),
            }
        }
        let r = probe(&fs.sys(), &fs.dev(), Some(&m));
        assert_eq!(r.is_complete(), needle.is_empty(), "{r}");
    }
    assert_eq!(std::fs::read(&core_dev).unwrap(), before);
    // No debugfs: the error says to mount it.
    std::fs::remove_dir_all(fs.sys().join("kernel/debug")).unwrap();
    let e = Board::open(&m, &p).unwrap_err();
    assert!(e.to_string().contains("mount -t debugfs"), "{e}");
}

#[test]
fn unrelated_uio_devices_do_not_fail_probe_or_open() {
    let m = Manifest::model(1);
    let fs = fake_board(&m);
    // Another driver's device: no maps, and a name only root can read.
    let other = fs.sys().join("class/uio/uio7");
    std::fs::create_dir_all(&other).unwrap();
    // `name` is a directory: reading it fails like an unreadable attribute.
    std::fs::create_dir_all(other.join("name")).unwrap();
    let r = probe(&fs.sys(), &fs.dev(), Some(&m));
    assert!(r.is_complete(), "{r}");
    assert_eq!(r.skipped.len(), 1, "{r}");
    assert_eq!(uio::find(&fs.sys(), "harrier-core0").unwrap().number, 0);
    // An unrelated device without its /dev node is no problem either.
    fs.add_uio(9, "axi-gpio", 0x4120_0000, 0x1000);
    std::fs::remove_file(fs.dev().join("uio9")).unwrap();
    let r = probe(&fs.sys(), &fs.dev(), Some(&m));
    assert!(r.is_complete(), "{r}");
}

#[test]
fn an_unaligned_reg_counts_its_page_offset_once() {
    let fs = FakeSys::new();
    // reg = <0x43c00100 0x100>: addr 0x43c00000, offset 0x100, size 0x1000.
    let dev = fs.add_uio_reg(0, "harrier-core0", 0x43C0_0100, 0x100);
    let info = uio::find(&fs.sys(), "harrier-core0").unwrap();
    assert_eq!(info.maps[0].layout(4096), (0x100, 0x1000, 0xF00));
    let p = LinuxPlatform::with_roots(fs.sys(), fs.dev());
    let h = p.open_uio("harrier-core0").unwrap();
    assert_eq!(
        h.regs.size(),
        0xF00,
        "the mapping is one page, not offset + size"
    );
    h.regs.write32(0, 0xC0DE_0001);
    drop(h);
    let bytes = std::fs::read(&dev).unwrap();
    assert_eq!(&bytes[0x100..0x104], &0xC0DE_0001u32.to_ne_bytes());
    // The old layout (unaligned addr, offset 0, the reg's size) maps the same registers.
    let old = harrier_driver::os::UioMap {
        index: 0,
        addr: 0x43C0_0100,
        size: 0x100,
        offset: 0,
    };
    assert_eq!(old.layout(4096), (0x100, 0x200, 0x100));
    assert!(uio::page_size() >= 4096);
}

#[test]
fn the_uncached_fallback_is_write_combine_and_einval_is_an_error() {
    use harrier_driver::os::udmabuf::{self, ioctl_missing};
    use harrier_driver::os::{CacheMode, UdmaBuf};
    use harrier_driver::{Direction, DmaMemory};
    let fs = FakeSys::new();
    let sys = fs.add_udmabuf("harrier-out0", 0x3F00_0000, 1 << 16, false);
    let info = udmabuf::find(&fs.sys(), "harrier-out0").unwrap();
    // O_SYNC alone is strongly ordered on ARM: sync_mode 2 (write-combine) first.
    let mut u = UdmaBuf::open(info.clone(), &fs.dev(), CacheMode::Uncached).unwrap();
    assert_eq!(read(sys.join("sync_mode")), "2");
    u.write(3, b"unaligned").unwrap();
    // A barrier, then the last line synced for the device: the kernel's Cache Sync drains
    // the L2C-310's store buffer, which a user-space dsb does not (host_path.rs).
    u.sync_for_device(0, 64, Direction::ToDevice).unwrap();
    assert_eq!(read(sys.join("sync_offset")), "32");
    assert_eq!(read(sys.join("sync_size")), "32");
    assert_eq!(read(sys.join("sync_for_device")), "1");
    std::fs::write(sys.join("sync_for_device"), "0").unwrap();
    drop(u);
    // S2MM's pre-sync goes in the device-write direction (DMA_FROM_DEVICE = 2).
    let mut c = UdmaBuf::open(info, &fs.dev(), CacheMode::Cached).unwrap();
    c.sync_for_device(0, 64, Direction::FromDevice).unwrap();
    assert_eq!(read(sys.join("sync_direction")), "2");
    assert_eq!(read(sys.join("sync_for_device")), "1");
    // Only "no such ioctl" falls back to sysfs; EINVAL (a bad range) is an error.
    assert!(ioctl_missing(nix::errno::Errno::ENOTTY));
    assert!(ioctl_missing(nix::errno::Errno::ENOSYS));
    assert!(!ioctl_missing(nix::errno::Errno::EINVAL));
    assert!(!ioctl_missing(nix::errno::Errno::EFAULT));
}

#[test]
fn s2mm_is_lent_for_writing_and_armed_with_the_buffers_capacity() {
    use harrier_driver::model::Device;
    use harrier_sim::Config;
    let cfg = Config::new(64, 48).with_max_corners(2);
    let (mut core, m) = one_core(fast(), &cfg);
    m.take_log(0);
    let px = squares(64, 48, 0);
    let got = core.run_frame_report(&px).unwrap();
    let s2mm_len = m
        .take_log(0)
        .into_iter()
        .find(|a| a.write && a.device == Device::Dma && a.offset == 0x58)
        .unwrap()
        .value;
    assert_eq!(s2mm_len as usize, Manifest::model(1).cores[0].output_bytes);
    // Records decoded from what was received: S2MM_LENGTH, not the armed length.
    assert_eq!(got.s2mm_bytes, 16 * (got.records.corners.len() + 1));
    assert!(m.violations().is_empty(), "{:?}", m.violations());
}

#[test]
fn dma_addresses_come_from_leases_and_must_be_aligned() {
    use harrier_driver::axi_dma::AxiDma;
    use harrier_driver::DmaBuffer;
    let m = Manifest::model(1);
    let model = harrier_driver::DeviceModel::new(&m);
    let dev = model.open_uio("harrier-dma0").unwrap();
    let mut dma = AxiDma::new("core0", dev.regs, 23).unwrap();
    let mut buf = DmaBuffer::new(model.open_buffer("harrier-in0").unwrap());
    let lease = buf.lend(4, 64).unwrap();
    match dma.start_mm2s(&lease) {
        Err(e @ DriverError::Unaligned { .. }) => {
            assert!(e.to_string().contains("0x10000004"), "{e}")
        }
        other => panic!("{other:?}"),
    }
    lease.reclaim(0).unwrap();
    // A buffer lent for reading cannot be an S2MM destination.
    let lease = buf.lend(0, 64).unwrap();
    assert!(matches!(
        dma.arm_s2mm(&lease),
        Err(DriverError::Unaligned { .. })
    ));
    lease.reclaim(0).unwrap();
    let lease = buf.lend_for_write(0, 64).unwrap();
    dma.arm_s2mm(&lease).unwrap(); // aligned, lent for writing: accepted
    lease.reclaim(0).unwrap();
}

#[test]
fn closing_a_core_soft_resets_its_dma() {
    use harrier_driver::model::Device;
    let (mut board, m) = Board::open_model(1).unwrap();
    let core = board.take_core(0).unwrap();
    m.take_log(0);
    drop(core);
    let log = m.take_log(0);
    assert!(
        log.iter()
            .any(|a| a.write && a.device == Device::Dma && a.offset == 0 && a.value & 4 != 0),
        "no DMACR.Reset write at close: {log:?}"
    );
    assert!(m.open_devices().is_empty());
}

#[test]
fn a_failed_reset_poisons_the_buffers_until_the_pl_is_reset() {
    use harrier_driver::Fault;
    use harrier_sim::Config;
    let cfg = Config::new(64, 48);
    let (mut core, m) = one_core(fast(), &cfg);
    let px = squares(64, 48, 0);
    m.inject(0, Fault::CoreHang);
    m.inject(0, Fault::ResetStuck);
    let e = core.run_frame(&px).unwrap_err();
    assert!(matches!(e, DriverError::Poisoned { .. }), "{e:?}");
    let text = e.to_string();
    assert!(
        text.contains("soft reset") && text.contains("harrier load"),
        "{text}"
    );
    assert!(core.is_poisoned());
    // Every later call refuses, even once the engine would reset again.
    m.clear_faults(0);
    for r in [
        core.run_frame(&px).map(|_| ()),
        core.reset(),
        core.recover(),
    ] {
        assert!(matches!(r, Err(DriverError::Poisoned { .. })), "{r:?}");
    }
    // Reopened (after the PL reset that a reload does), the core runs.
    drop(core);
    let mut core = harrier_driver::Core::open(&Manifest::model(1).cores[0], &m, fast()).unwrap();
    core.configure(&cfg).unwrap();
    core.run_frame(&px).unwrap();
}

/// `harrier load` after a crash: a process armed core 1's S2MM at its output buffer and
/// enabled the core, then died (its devices closed, no `Drop` ran). Before the overlay
/// takes the buffers away, every engine is stopped.
#[test]
fn engines_a_crashed_owner_left_armed_are_stopped_before_the_buffers_go() {
    use harrier_driver::axi_dma::{bits, reg};
    use harrier_driver::board::{stop_engines, EngineStop};
    use harrier_driver::model::Device;
    use harrier_sim::regs::{bits as hbits, offset as hoff};

    let manifest = Manifest::model(2);
    let model = harrier_driver::DeviceModel::new(&manifest);
    let out_phys = model.open_buffer("harrier-out1").unwrap().phys_addr();
    {
        let dma = model.open_uio("harrier-dma1").unwrap();
        let core = model.open_uio("harrier-core1").unwrap();
        dma.regs.write32(reg::S2MM_DMACR, bits::CR_RS);
        dma.regs.write32(reg::S2MM_DA, out_phys as u32);
        dma.regs.write32(reg::S2MM_LENGTH, 4096);
        core.regs
            .write32(hoff::CONTROL as usize, hbits::CONTROL_ENABLE);
    } // the crash: the handles close
    let s2mm_sr = |m: &harrier_driver::DeviceModel| m.peek(1, Device::Dma, reg::S2MM_DMASR);
    assert_eq!(s2mm_sr(&model) & bits::SR_HALTED, 0, "armed");

    let report = stop_engines(&manifest, &model, fast().reset_timeout).unwrap();
    assert_eq!(
        report,
        [
            EngineStop::Stopped {
                core: "core0".into(),
                was_running: false,
                core_disabled: true
            },
            EngineStop::Stopped {
                core: "core1".into(),
                was_running: true,
                core_disabled: true
            },
        ]
    );
    assert_ne!(s2mm_sr(&model) & bits::SR_HALTED, 0, "S2MM halted");
    assert_eq!(model.peek(1, Device::Dma, reg::S2MM_DMACR) & bits::CR_RS, 0);
    assert_eq!(
        model.peek(1, Device::Core, hoff::CONTROL as usize) & hbits::CONTROL_ENABLE,
        0,
        "the core disabled"
    );
    // A core still open is not touched.
    let mut board = Board::open(&manifest, &model).unwrap();
    assert!(matches!(
        stop_engines(&manifest, &model, fast().reset_timeout),
        Err(DriverError::Busy { .. })
    ));
    let core = board.core_mut(1).unwrap();
    core.configure(&harrier_sim::Config::new(64, 48)).unwrap();
    core.run_frame(&squares(64, 48, 0)).unwrap();
    drop(board);
    // No overlay: nothing to stop.
    let fs = FakeSys::new();
    fs.add_fpga_manager("operating");
    fs.set_clock(manifest.pl_clock_hz, 1);
    let linux = LinuxPlatform::with_roots(fs.sys(), fs.dev());
    assert_eq!(
        stop_engines(&manifest, &linux, fast().reset_timeout).unwrap(),
        [
            EngineStop::Absent {
                core: "core0".into()
            },
            EngineStop::Absent {
                core: "core1".into()
            },
        ]
    );
    // The PL down: no register touched.
    model.set_pl("unknown", 0);
    assert_eq!(
        stop_engines(&manifest, &model, fast().reset_timeout).unwrap(),
        [EngineStop::PlDown]
    );
    assert!(model.violations().is_empty(), "{:?}", model.violations());
}
