//! The device model is a faithful fake: the Harris core's registers behave as
//! `harrier_sim::regs` says, and the driver's register sequences follow PG021.

use harrier_driver::axi_dma::reg as dreg;
use harrier_driver::model::{Access, Device};
use harrier_driver::{Board, Manifest, Platform};
use harrier_sim::regs::{self, bits, offset, Access as Acc};
use harrier_sim::Config;

use crate::helpers::*;

#[test]
fn core_registers_follow_the_register_map() {
    let manifest = Manifest::model(1);
    let m = harrier_driver::DeviceModel::new(&manifest);
    let dev = m.open_uio("harrier-core0").unwrap();
    let r = &dev.regs;
    for reg in regs::REGISTERS {
        let off = reg.offset as usize;
        // (the model's manifest is a grid build: CAPS.GRID set, the rest as the map says)
        assert_eq!(r.read32(off), reg.reset_in(true), "{} reset", reg.name);
    }
    for reg in regs::REGISTERS {
        let off = reg.offset as usize;
        if reg.name == "CONTROL" || reg.name == "STATUS" {
            continue;
        }
        let before = r.read32(off);
        r.write32(off, 0xFFFF_FFFF);
        let wm = reg.write_mask();
        assert_eq!(
            r.read32(off),
            (before & !wm) | wm,
            "{} after all ones",
            reg.name
        );
        r.write32(off, 0);
        assert_eq!(r.read32(off), before & !wm, "{} after zero", reg.name);
        let ro = reg.fields.iter().all(|f| f.access == Acc::Ro);
        if ro {
            assert_eq!(r.read32(off), before, "{} is read-only", reg.name);
        }
    }
    // Unmapped offsets read 0 and ignore writes.
    for off in [0x44usize, 0x100, 0xFFC] {
        r.write32(off, 0x1234_5678);
        assert_eq!(r.read32(off), 0);
    }
    // CONTROL: SOFT_RESET and CLEAR_COUNTERS read 0.
    r.write32(offset::CONTROL as usize, 0xF);
    assert_eq!(
        r.read32(offset::CONTROL as usize),
        bits::CONTROL_ENABLE | bits::CONTROL_IRQ_EN
    );
    // STATUS is RO except DONE (RW1C); writing 1s to an idle core changes nothing.
    r.write32(offset::STATUS as usize, 0xFFFF_FFFF);
    assert_eq!(r.read32(offset::STATUS as usize), 0);
}

#[test]
fn frames_counter_is_the_frame_number_and_clear_counters_zeroes_it() {
    let cfg = Config::new(48, 48);
    let (mut core, m) = one_core(fast(), &cfg);
    let px = squares(48, 48, 0);
    for n in 0..3 {
        assert_eq!(core.run_frame(&px).unwrap().end.frame, n);
    }
    assert_eq!(m.peek(0, Device::Core, offset::FRAMES as usize), 3);
    // A short frame counts as a size error; its record says so.
    let r = core.run_frame(&px[..100]).unwrap();
    assert_ne!(r.end.status & harrier_sim::record::flags::SHORT_FRAME, 0);
    assert_eq!(core.counters().size_errors, 1);
    let long: Vec<u8> = px.iter().chain(px.iter()).copied().collect();
    let r = core.run_frame(&long).unwrap();
    assert_ne!(r.end.status & harrier_sim::record::flags::LONG_FRAME, 0);
    assert_eq!(core.counters().size_errors, 2);
    core.reset().unwrap();
    assert_eq!(core.counters().frames, 0);
    assert_eq!(core.counters().size_errors, 0);
    assert_eq!(core.run_frame(&px).unwrap().end.frame, 0);
}

#[test]
fn a_new_configuration_applies_to_the_next_frame() {
    let cfg = Config::new(64, 48).with_threshold(1000);
    let (mut core, _m) = one_core(fast(), &cfg);
    let px = squares(64, 48, 2);
    let a = core.run_frame(&px).unwrap();
    core.configure(&cfg.with_threshold(u32::MAX - 1)).unwrap();
    let b = core.run_frame(&px).unwrap();
    assert!(!a.corners.is_empty());
    assert!(b.corners.is_empty());
}

fn writes(log: &[Access], device: Device) -> Vec<(usize, u32)> {
    log.iter()
        .filter(|a| a.write && a.device == device)
        .map(|a| (a.offset, a.value))
        .collect()
}

#[test]
fn the_driver_arms_s2mm_before_mm2s_and_writes_length_last() {
    let cfg = Config::new(64, 48);
    let (mut core, m) = one_core(fast(), &cfg);
    m.take_log(0);
    core.run_frame(&squares(64, 48, 0)).unwrap();
    let w = writes(&m.take_log(0), Device::Dma);
    let pos = |off| w.iter().position(|&(o, _)| o == off).unwrap();
    assert!(pos(dreg::S2MM_DA) < pos(dreg::S2MM_LENGTH));
    assert!(pos(dreg::S2MM_LENGTH) < pos(dreg::MM2S_SA));
    assert!(pos(dreg::MM2S_SA) < pos(dreg::MM2S_LENGTH));
    assert_eq!(w[pos(dreg::MM2S_LENGTH)].1, 64 * 48);
    // S2MM is armed with the output buffer's capacity, not the expected record bytes
    // (PG021: a packet longer than LENGTH is undefined).
    assert_eq!(
        w[pos(dreg::S2MM_LENGTH)].1 as usize,
        harrier_driver::Manifest::model(1).cores[0].output_bytes
    );
    // No transfer register is written after MM2S_LENGTH except interrupt acknowledges.
    let after: Vec<_> = w[pos(dreg::MM2S_LENGTH) + 1..]
        .iter()
        .map(|&(o, _)| o)
        .collect();
    assert!(
        after
            .iter()
            .all(|&o| o == dreg::MM2S_DMASR || o == dreg::S2MM_DMASR),
        "{after:x?}"
    );
}

#[test]
fn a_core_is_owned_once() {
    let manifest = Manifest::model(2);
    let m = harrier_driver::DeviceModel::new(&manifest);
    let mut board = Board::open(&manifest, &m).unwrap();
    // A second opener of the same devices gets Busy, not a shared device.
    assert!(matches!(
        Board::open(&manifest, &m),
        Err(harrier_driver::DriverError::Busy { .. })
    ));
    let c0 = board.take_core(0).unwrap();
    assert!(matches!(
        board.take_core(0),
        Err(harrier_driver::DriverError::NoSuchCore { .. })
    ));
    assert!(board.take_core(7).is_err());
    drop(c0);
    drop(board);
    assert!(m.open_devices().is_empty());
    Board::open(&manifest, &m).unwrap();
}

#[test]
fn bad_configurations_are_refused_before_the_hardware() {
    let (mut core, _m) = one_core(fast(), &Config::new(64, 64));
    use harrier_driver::DriverError::{BufferTooSmall, TransferLength};
    assert!(matches!(
        core.configure(&Config::new(8, 64)),
        Err(harrier_driver::DriverError::Config { .. })
    ));
    assert!(matches!(
        core.configure(&Config::new(64, 64).with_k(20000)),
        Err(harrier_driver::DriverError::Config { .. })
    ));
    assert!(matches!(
        core.configure(&Config::new(64, 64).with_max_corners(1 << 20)),
        Err(BufferTooSmall { .. })
    ));
    assert!(matches!(core.run_frame(&[]), Err(TransferLength { .. })));
    let too_big = vec![0u8; core.max_frame_bytes() + 1];
    assert!(core.run_frame(&too_big).is_err());
    // Still works.
    core.run_frame(&vec![0u8; 64 * 64]).unwrap();
}

#[test]
fn a_dropped_core_leaves_the_hardware_quiet() {
    let (mut core, m) = one_core(fast(), &Config::new(48, 48));
    core.run_frame(&squares(48, 48, 0)).unwrap();
    drop(core);
    assert_eq!(m.peek(0, Device::Core, offset::CONTROL as usize), 0);
    assert_eq!(
        m.peek(0, Device::Dma, dreg::MM2S_DMACR) & 1,
        0,
        "MM2S stopped"
    );
    assert_eq!(
        m.peek(0, Device::Dma, dreg::S2MM_DMACR) & 1,
        0,
        "S2MM stopped"
    );
    assert!(m.open_devices().is_empty());
}
