//! Every injected fault: the right typed error within the timeout, the core recovered,
//! the next frame correct, nothing left open.

use std::time::{Duration, Instant};

use harrier_driver::axi_dma::{Channel, DmaFault};
use harrier_driver::{Board, DriverError, Fault, Manifest, WaitMode};
use harrier_sim::{model, Config, DecodeError};

use crate::helpers::*;

const W: u32 = 64;
const H: u32 = 48;

fn cfg() -> Config {
    Config::new(W, H).with_threshold(1000)
}

/// Runs a good frame, injects `fault`, checks the error with `check`, then checks that
/// two more frames are correct and the frame numbers carry on. The faulty frame has an
/// end-of-frame record either way (the core finished it, or a SOFT_RESET closed it as
/// ABORTED); `stale` is the number of transfers the core still held after the recovery
/// (what S2MM could not take before its reset), drained and dropped by the driver.
fn fault_then_recover(mode: WaitMode, fault: Fault, stale: u64, check: impl Fn(&DriverError)) {
    let mut opts = fast();
    opts.wait = mode;
    let (mut core, m) = one_core(opts, &cfg());
    let px = squares(W, H, 3);
    let want = |frame| model::run_frame(&px, &cfg(), frame);
    let good = core.run_frame(&px).unwrap();
    assert_eq!(good.corners, want(0).corners);

    m.inject(0, fault);
    let t0 = Instant::now();
    let err = core.run_frame(&px).expect_err("the fault must show");
    let took = t0.elapsed();
    check(&err);
    // Bounded by the timeout (the deadline is computed once per frame), with a wide
    // margin for a loaded machine: a driver that waited on would take far longer.
    assert!(
        took < opts.timeout + Duration::from_secs(2),
        "{fault:?}: took {took:?}"
    );
    assert_eq!(core.stats().recoveries, 1, "{fault:?}: recovered once");
    assert_eq!(
        core.counters().frames,
        2,
        "{fault:?}: the faulty frame has its record"
    );
    assert_eq!(core.stats().stale_transfers, stale, "{fault:?}");

    // The next frames are correct. The counters are kept across a recovery, so the
    // frame number is FRAMES at the start (a frame the core finished counts).
    for _ in 0..2 {
        let frames = core.counters().frames;
        let got = core.run_frame_report(&px).unwrap();
        let want = want(frames);
        assert_eq!(got.records.corners, want.corners, "{fault:?}");
        assert_eq!(got.records.end.frame, frames, "{fault:?}");
        assert_eq!(got.records.end.status, want.end.status, "{fault:?}");
        assert_eq!(got.s2mm_bytes, want.bytes().len(), "{fault:?}");
        assert!(!got.aborted, "{fault:?}");
    }
    assert!(m.violations().is_empty(), "{:?}", m.violations());
    drop(core);
    assert!(m.open_devices().is_empty(), "{:?}", m.open_devices());
}

fn dma_error(channel: Channel, fault: DmaFault) {
    for mode in [WaitMode::Interrupt, WaitMode::Poll] {
        // An S2MM error halts S2MM before it takes the frame's records: they wait in
        // the core for the drain after the restart.
        let stale = u64::from(channel == Channel::S2mm);
        fault_then_recover(
            mode,
            Fault::DmaError { channel, fault },
            stale,
            |e| match e {
                DriverError::Dma {
                    channel: c,
                    fault: f,
                    status,
                    ..
                } => {
                    assert_eq!((*c, *f), (channel, fault), "{e}");
                    assert_ne!(status & fault.bit(), 0);
                }
                other => panic!("expected a DMA error, got {other}"),
            },
        );
    }
}

#[test]
fn dma_slave_error_on_mm2s() {
    dma_error(Channel::Mm2s, DmaFault::Slave);
}

#[test]
fn dma_slave_error_on_s2mm() {
    dma_error(Channel::S2mm, DmaFault::Slave);
}

#[test]
fn dma_decode_error() {
    dma_error(Channel::Mm2s, DmaFault::Decode);
    dma_error(Channel::S2mm, DmaFault::Decode);
}

#[test]
fn dma_internal_error() {
    dma_error(Channel::S2mm, DmaFault::Internal);
    dma_error(Channel::Mm2s, DmaFault::Internal);
}

#[test]
fn a_core_that_never_finishes_times_out() {
    for mode in [WaitMode::Interrupt, WaitMode::Poll] {
        fault_then_recover(mode, Fault::CoreHang, 0, |e| match e {
            DriverError::Timeout {
                core_status,
                timeout,
                ..
            } => {
                assert_eq!(*timeout, fast().timeout);
                assert_ne!(core_status & harrier_sim::regs::bits::STATUS_BUSY, 0, "{e}");
            }
            other => panic!("expected a timeout, got {other}"),
        });
    }
}

#[test]
fn a_short_s2mm_transfer_is_rejected_by_the_decoder() {
    for (missing, want) in [(16usize, "NoEnd"), (5, "Length")] {
        fault_then_recover(
            WaitMode::Interrupt,
            Fault::ShortS2mm {
                missing_bytes: missing,
            },
            0,
            |e| match e {
                DriverError::Records { source, bytes, .. } => {
                    assert_ne!(bytes % 16 == 0, want == "Length");
                    match (want, source) {
                        ("NoEnd", DecodeError::NoEnd { .. }) => {}
                        ("Length", DecodeError::Length { .. }) => {}
                        _ => panic!("{want}: got {source}"),
                    }
                }
                other => panic!("expected bad records, got {other}"),
            },
        );
    }
}

#[test]
fn a_core_that_overflows_its_corner_cap_is_caught_by_the_received_length() {
    // MAX_CORNERS = 2: S2MM is armed with the whole buffer; a core that ignores the cap
    // sends more than 3 records, and S2MM_LENGTH says so.
    let c = cfg().with_max_corners(2);
    let px = squares(W, H, 3);
    let all = model::run_frame(&px, &cfg(), 0);
    assert!(
        all.corners.len() > 2,
        "the test frame needs more than 2 corners"
    );
    let (mut core, m) = one_core(fast(), &c);
    let capped = core.run_frame(&px).unwrap();
    assert!(
        capped.end.overflow(),
        "a legal cap sets OVERFLOW, not an error"
    );
    assert_eq!(capped.corners, all.corners[..2]);

    m.inject(0, Fault::CornerOverflow);
    match core.run_frame(&px) {
        Err(DriverError::Mismatch {
            expected, found, ..
        }) => assert_eq!((expected, found), (48, 16 * (all.corners.len() as u64 + 1))),
        other => panic!("expected the received length refused, got {other:?}"),
    }
    let frames = core.counters().frames;
    let next = core.run_frame(&px).unwrap();
    assert_eq!(next.corners, all.corners[..2]);
    assert_eq!(next.end.frame, frames);
}

#[test]
fn a_spurious_interrupt_is_counted_and_the_frame_is_correct() {
    // The spurious event fires as the driver enables the line; the driver counts it when
    // nothing has moved by its next look. MM2S is held back 200 ms, so a thread descheduled
    // on a loaded machine still finds nothing moved (at the default 200 us, a CI run once
    // found MM2S done and rightly counted no spurious event).
    let mut opts = fast();
    opts.timeout = Duration::from_secs(10);
    let (mut core, m) = one_core(opts, &cfg());
    m.set_latency(0, Duration::from_millis(200));
    let px = squares(W, H, 1);
    m.inject(0, Fault::SpuriousInterrupt);
    let got = core.run_frame(&px).unwrap();
    assert_eq!(got.corners, model::run_frame(&px, &cfg(), 0).corners);
    assert_eq!(core.stats().spurious_interrupts, 1);
    assert_eq!(core.stats().recoveries, 0);
    let got = core.run_frame(&px).unwrap();
    assert_eq!(got.end.frame, 1);
    assert_eq!(core.stats().spurious_interrupts, 1);
}

#[test]
fn a_missed_interrupt_is_found_at_the_deadline() {
    let (mut core, m) = one_core(fast(), &cfg());
    let px = squares(W, H, 2);
    m.inject(0, Fault::MissedInterrupt);
    let t0 = Instant::now();
    let got = core.run_frame(&px).unwrap();
    assert!(t0.elapsed() >= fast().timeout, "found only at the deadline");
    assert_eq!(got.corners, model::run_frame(&px, &cfg(), 0).corners);
    assert_eq!(core.stats().missed_interrupts, 1);
    // The next frame has its interrupt: no second miss is counted. (The counter says so
    // whatever the machine's load; a wall-clock bound would not.)
    core.run_frame(&px).unwrap();
    assert_eq!(
        core.stats().missed_interrupts,
        1,
        "the next frame has its interrupt"
    );
}

#[test]
fn a_wrong_core_identity_is_refused_at_open() {
    let manifest = Manifest::model(2);
    let m = harrier_driver::DeviceModel::new(&manifest);
    m.inject(
        1,
        Fault::WrongIdentity {
            id: 0xDEAD_BEEF,
            version: harrier_sim::regs::VERSION_VALUE,
        },
    );
    match Board::open(&manifest, &m) {
        Err(DriverError::Identity {
            core,
            register: "ID",
            found: 0xDEAD_BEEF,
            ..
        }) => assert_eq!(core, "core1"),
        other => panic!("expected an identity error, got {other:?}"),
    }
    assert!(
        m.open_devices().is_empty(),
        "a failed open leaves nothing owned"
    );
    m.inject(
        1,
        Fault::WrongIdentity {
            id: harrier_sim::regs::ID_VALUE,
            version: 0x0002_0000,
        },
    );
    assert!(matches!(
        Board::open(&manifest, &m),
        Err(DriverError::UnsupportedVersion {
            found: 0x0002_0000,
            ..
        })
    ));
    m.inject(
        1,
        Fault::WrongIdentity {
            id: harrier_sim::regs::ID_VALUE,
            version: 0x0001_0001,
        },
    );
    assert!(matches!(
        Board::open(&manifest, &m),
        Err(DriverError::Identity {
            register: "VERSION",
            ..
        })
    ));
    m.clear_faults(1);
    let mut board = Board::open(&manifest, &m).unwrap();
    board.core_mut(1).unwrap().configure(&cfg()).unwrap();
    board
        .core_mut(1)
        .unwrap()
        .run_frame(&squares(W, H, 0))
        .unwrap();
}

#[test]
fn faults_on_one_core_leave_the_others_alone() {
    let (mut board, m) = Board::open_model_with(3, fast()).unwrap();
    let px = squares(W, H, 4);
    let want = model::run_frame(&px, &cfg(), 0);
    for i in 0..3 {
        board.core_mut(i).unwrap().configure(&cfg()).unwrap();
    }
    m.inject(1, Fault::CoreHang);
    let handles: Vec<_> = board
        .take_all()
        .into_iter()
        .map(|mut c| {
            let px = px.clone();
            std::thread::spawn(move || c.run_frame(&px))
        })
        .collect();
    for (i, h) in handles.into_iter().enumerate() {
        let r = h.join().unwrap();
        if i == 1 {
            assert!(matches!(r, Err(DriverError::Timeout { .. })), "{r:?}");
        } else {
            assert_eq!(r.unwrap().corners, want.corners);
        }
    }
}
