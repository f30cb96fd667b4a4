//! Bit-exact co-simulation of the Verilated harris_core against harrier-sim: every
//! shared image, adversarial frames, random input gaps and output backpressure, frame
//! errors, registers, back-to-back frames. Every comparison is of the output bytes
//! (all but the cycles field) and, where tapped, of the intermediate stages.
#![cfg(feature = "rtl")]

use std::path::PathBuf;

use harrier_rtl::{offsets, same_except_cycles, Nms, RtlCore, Stall, Taps};
use harrier_sim::model::{self, ideal_cycles};
use harrier_sim::{record::flags, regs, spec, Config};

// ---------------------------------------------------------------- helpers

fn images_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/images")
}

fn images() -> Vec<(String, u32, u32, Vec<u8>)> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(images_dir())
        .expect("images directory")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    paths.sort();
    assert!(!paths.is_empty(), "no images in {}", images_dir().display());
    paths
        .iter()
        .map(|p| {
            let img = image::open(p).expect("decode").to_luma8();
            let (w, h) = img.dimensions();
            let name = p.file_stem().unwrap().to_string_lossy().into_owned();
            (name, w, h, img.into_raw())
        })
        .collect()
}

fn crop(p: &[u8], w: u32, x0: u32, y0: u32, cw: u32, ch: u32) -> Vec<u8> {
    let mut out = Vec::with_capacity((cw * ch) as usize);
    for y in y0..y0 + ch {
        let row = (y * w + x0) as usize;
        out.extend_from_slice(&p[row..row + cw as usize]);
    }
    out
}

/// A small deterministic generator for the synthetic frames.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> u8 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 56) as u8
    }
}

const STALLS: [(u32, u32); 3] = [(30, 30), (75, 0), (0, 75)];

/// Runs `stream` on the RTL (fresh core of the build with `nms`, FRAMES = 0) and on the
/// model; asserts the bytes agree except the cycles field, and returns the RTL's run.
fn check(
    nms: Nms,
    name: &str,
    stream: &[u8],
    cfg: &Config,
    stall: &Stall,
    taps: bool,
) -> harrier_rtl::StreamRun {
    let mut core = RtlCore::with_nms(nms).unwrap();
    core.configure(cfg).unwrap();
    if taps {
        core.capture_taps(cfg.width, cfg.height);
    }
    let run = core.run_stream(stream, stall).unwrap();
    let want = model::run_stream(stream, cfg, 0);
    let got = harrier_sim::decode_frame(&run.bytes);
    assert!(
        same_except_cycles(&run.bytes, &want.bytes()),
        "{name} {}x{} {stall:?}: RTL {:?}\nmodel {:?}",
        cfg.width,
        cfg.height,
        got.map(|f| (f.corners.len(), f.end)),
        (want.corners.len(), want.end)
    );
    assert_eq!(
        core.read_reg(offsets::DETECTED).unwrap(),
        want.detected,
        "{name}: DETECTED"
    );
    assert_eq!(core.read_reg(offsets::CORNERS).unwrap(), want.end.corners);
    if let Some(t) = core.take_taps().filter(|_| taps) {
        compare_taps(name, &t, stream, cfg);
    }
    run
}

fn compare_taps(name: &str, t: &Taps, stream: &[u8], cfg: &Config) {
    let mut px = stream.to_vec();
    px.resize(cfg.pixels(), 0);
    let st = model::stages(&px, cfg);
    let (w, h) = (st.width, st.height);
    let (m1, m2) = (spec::DERIV_RADIUS, spec::SCORE_MARGIN);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if (m1..w - m1).contains(&x) && (m1..h - m1).contains(&y) {
                assert_eq!(
                    (t.ix[i], t.iy[i]),
                    (st.ix[i], st.iy[i]),
                    "{name}: Ix, Iy at ({x}, {y})"
                );
            }
            if (m2..w - m2).contains(&x) && (m2..h - m2).contains(&y) {
                assert_eq!(
                    (t.sxx[i], t.syy[i], t.sxy[i]),
                    (st.sxx[i], st.syy[i], st.sxy[i]),
                    "{name}: S at ({x}, {y})"
                );
            }
            // the RTL masks the score map to the scored region, as the model defines it
            assert_eq!(t.score[i], st.score[i], "{name}: score at ({x}, {y})");
        }
    }
}

// ---------------------------------------------------------------- shared images

#[test]
fn every_shared_image_is_bit_exact_with_taps() {
    for (name, w, h, px) in images() {
        let cfg = Config::new(w, h);
        let run = check(Nms::Logarithmic, &name, &px, &cfg, &Stall::NONE, true);
        // no stalls, no backlog: the model's ideal count is the RTL's
        assert_eq!(
            run.measured_cycles,
            ideal_cycles(w, h, px.len()) as u64,
            "{name}: measured cycles"
        );
        let end = harrier_sim::decode_frame(&run.bytes).unwrap().end;
        assert_eq!(end.cycles as u64, run.measured_cycles, "{name}: EOF cycles");
        if name == "wide_sail_1241x376" {
            let c = run.measured_cycles as f64;
            assert!((c - 466_616.0).abs() / 466_616.0 < 0.02, "{c} cycles");
            eprintln!(
                "wide_sail 1241x376: {} cycles, {:.1} fps at 166 MHz",
                run.measured_cycles,
                166e6 / c
            );
        }
    }
}

#[test]
fn shared_image_crops_under_random_stalls() {
    for (k, (name, w, h, px)) in images().into_iter().enumerate() {
        let (cw, ch) = (96.min(w), 64.min(h));
        let c = crop(&px, w, (w - cw) / 2, (h - ch) / 2, cw, ch);
        let cfg = Config::new(cw, ch).with_threshold(1000);
        for (s, &(gi, go)) in STALLS.iter().enumerate() {
            check(
                Nms::Logarithmic,
                &name,
                &c,
                &cfg,
                &Stall::random(gi, go, (k * 10 + s) as u64),
                false,
            );
        }
    }
}

#[test]
fn wide_sail_under_stalls() {
    let (name, w, h, px) = images()
        .into_iter()
        .find(|i| i.0 == "wide_sail_1241x376")
        .expect("wide_sail_1241x376.png");
    check(
        Nms::Logarithmic,
        &name,
        &px,
        &Config::new(w, h),
        &Stall::random(20, 20, 7),
        false,
    );
}

// ---------------------------------------------------------------- adversarial frames

fn synthetic() -> Vec<(String, u32, u32, Vec<u8>)> {
    let mut v = Vec::new();
    let (w, h) = (64u32, 48u32);
    let n = (w * h) as usize;
    for c in [0u8, 128, 255] {
        v.push((format!("constant {c}"), w, h, vec![c; n]));
    }
    for s in [1u32, 2, 3, 4, 5, 8, 16] {
        let p = (0..n as u32)
            .map(|i| {
                if ((i % w) / s + (i / w) / s) % 2 == 0 {
                    0
                } else {
                    255
                }
            })
            .collect();
        v.push((format!("checkerboard {s}"), w, h, p));
    }
    for (x, y) in [(32u32, 24u32), (6, 6), (57, 41), (3, 20), (10, 45)] {
        let mut p = vec![0u8; n];
        p[(y * w + x) as usize] = 255;
        v.push((format!("impulse at {x},{y}"), w, h, p.clone()));
        let inv: Vec<u8> = p.iter().map(|&q| 255 - q).collect();
        v.push((format!("dark impulse at {x},{y}"), w, h, inv));
    }
    let vert = (0..n as u32)
        .map(|i| if i % w < 30 { 0 } else { 255 })
        .collect();
    v.push(("vertical edge".into(), w, h, vert));
    let horz = (0..n as u32)
        .map(|i| if i / w < 20 { 255 } else { 0 })
        .collect();
    v.push(("horizontal edge".into(), w, h, horz));
    let diag = (0..n as u32)
        .map(|i| if i % w > i / w { 255 } else { 0 })
        .collect();
    v.push(("diagonal edge".into(), w, h, diag));
    let quad = (0..n as u32)
        .map(|i| if (i % w < 32) ^ (i / w < 24) { 255 } else { 0 })
        .collect();
    v.push(("four quadrants".into(), w, h, quad));
    let mut g = Lcg(1);
    v.push(("noise".into(), w, h, (0..n).map(|_| g.next()).collect()));
    let mut g = Lcg(2);
    v.push((
        "smallest 16x16 noise".into(),
        16,
        16,
        (0..256).map(|_| g.next()).collect(),
    ));
    let sq: Vec<u8> = (0..256u32)
        .map(|i| {
            if (6..10).contains(&(i % 16)) && (6..10).contains(&(i / 16)) {
                255
            } else {
                0
            }
        })
        .collect();
    v.push(("smallest 16x16 square".into(), 16, 16, sq));
    let mut g = Lcg(3);
    let mw = spec::MAX_SIDE;
    v.push((
        "width = MAX_WIDTH noise".into(),
        mw,
        16,
        (0..mw as usize * 16).map(|_| g.next()).collect(),
    ));
    let mut g = Lcg(4);
    v.push((
        "height = MAX_HEIGHT noise".into(),
        16,
        mw,
        (0..mw as usize * 16).map(|_| g.next()).collect(),
    ));
    v
}

#[test]
fn adversarial_frames_with_taps() {
    for (name, w, h, px) in synthetic() {
        for thr in [spec::DEFAULT_THRESHOLD, 0] {
            let cfg = Config::new(w, h).with_threshold(thr);
            let run = check(Nms::Logarithmic, &name, &px, &cfg, &Stall::NONE, true);
            let ideal = ideal_cycles(w, h, px.len()) as u64;
            // exact, unless the records of corners in the last slots are still queued
            // when the frame ends (output backlog: 2 beats per record)
            let m = run.measured_cycles;
            assert!(
                (ideal..=ideal + 8).contains(&m),
                "{name}: {m} cycles, ideal {ideal}"
            );
        }
    }
}

#[test]
fn adversarial_frames_under_random_stalls() {
    for (k, (name, w, h, px)) in synthetic().into_iter().enumerate() {
        let cfg = Config::new(w, h).with_threshold(0);
        for (s, &(gi, go)) in STALLS.iter().enumerate() {
            check(
                Nms::Logarithmic,
                &name,
                &px,
                &cfg,
                &Stall::random(gi, go, (100 + k * 10 + s) as u64),
                false,
            );
        }
    }
}

// ---------------------------------------------------------------- the factored NMS build

#[test]
fn the_factored_nms_build_is_bit_exact_too() {
    // NMS_LOG = 0 reports itself in CAPS; the default build reports NMS_LOG = 1.
    let nms_log = |nms| {
        RtlCore::with_nms(nms)
            .unwrap()
            .read_reg(offsets::CAPS)
            .unwrap()
            >> 28
            & 1
    };
    assert_eq!(nms_log(Nms::Logarithmic), 1);
    assert_eq!(nms_log(Nms::Factored), 0);
    // Every shared image whole, with the ideal cycle count (both NMS architectures take
    // 3 cycles), and every adversarial frame under random stalls. (The taps end at the
    // score, before the NMS: the default build's tests cover them.)
    for (name, w, h, px) in images() {
        let run = check(
            Nms::Factored,
            &name,
            &px,
            &Config::new(w, h),
            &Stall::NONE,
            false,
        );
        assert_eq!(
            run.measured_cycles,
            ideal_cycles(w, h, px.len()) as u64,
            "{name}"
        );
    }
    for (k, (name, w, h, px)) in synthetic().into_iter().enumerate() {
        let cfg = Config::new(w, h).with_threshold(0);
        let stall = Stall::random(30, 30, (500 + k) as u64);
        check(Nms::Factored, &name, &px, &cfg, &stall, false);
    }
}

#[test]
fn extreme_k_and_corner_cap() {
    let (w, h) = (64u32, 48u32);
    let mut g = Lcg(9);
    let px: Vec<u8> = (0..w * h).map(|_| g.next()).collect();
    for k in [0u32, 1, 2621, spec::K_MAX] {
        let cfg = Config::new(w, h).with_threshold(0).with_k(k);
        check(Nms::Logarithmic, "k sweep", &px, &cfg, &Stall::NONE, false);
    }
    for cap in [0u32, 1, 5, 20] {
        let cfg = Config::new(w, h).with_threshold(0).with_max_corners(cap);
        check(
            Nms::Logarithmic,
            "corner cap",
            &px,
            &cfg,
            &Stall::random(20, 50, cap as u64),
            false,
        );
        let out = model::run_stream(&px, &cfg, 0);
        assert!(
            out.end.overflow(),
            "the cap must act: {} detected",
            out.detected
        );
    }
    for thr in [u32::MAX, i32::MAX as u32, 1 << 20] {
        check(
            Nms::Logarithmic,
            "threshold",
            &px,
            &Config::new(w, h).with_threshold(thr),
            &Stall::NONE,
            false,
        );
    }
}

// ---------------------------------------------------------------- frame errors

fn noise(w: u32, h: u32, seed: u64) -> Vec<u8> {
    let mut g = Lcg(seed);
    (0..w * h).map(|_| g.next()).collect()
}

/// Runs frames one after another on one core, with registers rewritten between them,
/// each against the model with the FRAMES counter it must carry and one
/// [`GridState`](harrier_sim::GridState) carried through them all (with a grid, the cells'
/// thresholds adapt from frame to frame; without, the model is `run_stream`'s). Checks the
/// bytes (but cycles), the counters and STATUS; returns the corner records sent.
fn run_sequence(frames: &[(Vec<u8>, Config)], stall: &Stall) -> usize {
    let mut core = RtlCore::new().unwrap();
    let mut state = harrier_sim::GridState::default();
    let (mut size_errors, mut sent) = (0, 0);
    for (n, (stream, cfg)) in frames.iter().enumerate() {
        core.configure(cfg).unwrap();
        let run = core
            .run_stream(
                stream,
                &Stall {
                    seed: stall.seed + n as u64,
                    ..*stall
                },
            )
            .unwrap();
        let want = model::run_stream_adaptive(&mut state, stream, cfg, n as u32);
        let got = harrier_sim::decode_frame(&run.bytes).unwrap();
        assert!(
            same_except_cycles(&run.bytes, &want.bytes()),
            "frame {n} ({}x{}, {:?}, {} beats): RTL {} corners {:?}\nmodel {} {:?}",
            cfg.width,
            cfg.height,
            cfg.grid,
            stream.len(),
            got.corners.len(),
            got.end,
            want.corners.len(),
            want.end
        );
        // stalls and the grid's selection can only add cycles to the ideal count; a long
        // frame's flush runs while its extra beats are dropped (SPEC.md §6)
        if cfg.validate().is_ok() && stream.len() <= cfg.pixels() {
            assert!(got.end.cycles >= ideal_cycles(cfg.width, cfg.height, stream.len()));
        }
        assert_eq!(
            core.read_reg(offsets::DETECTED).unwrap(),
            want.detected,
            "frame {n}"
        );
        assert_eq!(
            core.read_reg(offsets::CORNERS).unwrap(),
            want.end.corners,
            "frame {n}"
        );
        let status = core.read_reg(offsets::STATUS).unwrap();
        let s = want.end.status as u32;
        assert_eq!((status >> 2) & 0x1F, s, "frame {n}: STATUS flags");
        assert_eq!(status & 0b11, 0b10, "frame {n}: DONE set, not BUSY");
        if s & (flags::SHORT_FRAME | flags::LONG_FRAME) as u32 != 0 {
            size_errors += 1;
        }
        assert_eq!(core.read_reg(offsets::SIZE_ERRORS).unwrap(), size_errors);
        assert_eq!(core.read_reg(offsets::FRAMES).unwrap(), n as u32 + 1);
        assert_eq!(core.read_reg(offsets::CYCLES).unwrap(), got.end.cycles);
        core.write_reg(offsets::STATUS, 0b10).unwrap(); // clear DONE
        sent += want.corners.len();
    }
    sent
}

#[test]
fn short_long_and_bad_frames_are_flagged_and_the_next_frame_is_correct() {
    let (w, h) = (48u32, 40u32);
    let cfg = Config::new(w, h).with_threshold(500);
    let good = noise(w, h, 11);
    let n = good.len();
    let mut frames = vec![(good.clone(), cfg)];
    for len in [n - 1, n / 2, w as usize * 7, 1] {
        frames.push((good[..len].to_vec(), cfg)); // SHORT_FRAME
        frames.push((good.clone(), cfg));
    }
    for extra in [1usize, 17, n] {
        let mut long = good.clone();
        long.extend(noise(extra as u32, 1, 12)); // LONG_FRAME
        frames.push((long, cfg));
        frames.push((good.clone(), cfg));
    }
    for bad in [
        Config::new(15, h),
        Config::new(w, 15),
        Config::new(spec::MAX_SIDE + 1, h),
        Config::new(w, spec::MAX_SIDE + 1),
        Config::new(0, 0),
        cfg.with_k(spec::K_MAX + 1),
    ] {
        frames.push((good.clone(), bad)); // BAD_CONFIG, whole frame
        frames.push((good[..5].to_vec(), bad)); // BAD_CONFIG, a few beats
        frames.push((good.clone(), cfg));
    }
    run_sequence(&frames, &Stall::NONE);
    run_sequence(&frames, &Stall::random(40, 40, 1000));
}

#[test]
fn back_to_back_frames_of_different_sizes_with_registers_changed() {
    let mut frames = Vec::new();
    for (i, &(w, h)) in [
        (64u32, 48u32),
        (16, 16),
        (200, 20),
        (33, 77),
        (64, 48),
        (2048, 16),
    ]
    .iter()
    .enumerate()
    {
        let cfg = Config::new(w, h)
            .with_threshold([0, 300, 5000, 100][i % 4])
            .with_k([2621, 0, 16383, 1000][i % 4])
            .with_max_corners([8192, 3, 50, 0][i % 4]);
        frames.push((noise(w, h, 20 + i as u64), cfg));
    }
    run_sequence(&frames, &Stall::NONE);
    run_sequence(&frames, &Stall::random(25, 60, 77));
}

#[test]
fn continuous_stream_of_frames_without_gaps_between_them() {
    // One DMA transfer after another with no idle cycle in between, under stalls.
    let (w, h) = (40u32, 32u32);
    let cfg = Config::new(w, h).with_threshold(200);
    let frames: Vec<Vec<u8>> = (0..4).map(|i| noise(w, h, 40 + i)).collect();
    let mut short = frames[1].clone();
    short.truncate(500);
    let streams: Vec<&[u8]> = vec![&frames[0], &short, &frames[2], &frames[3]];
    for stall in [
        Stall::NONE,
        Stall::random(30, 30, 5),
        Stall::random(0, 80, 6),
    ] {
        let mut core = RtlCore::new().unwrap();
        core.configure(&cfg).unwrap();
        let runs = core.run_streams(&streams, &stall).unwrap();
        for (n, (run, s)) in runs.iter().zip(&streams).enumerate() {
            let want = model::run_stream(s, &cfg, n as u32);
            assert!(
                same_except_cycles(&run.bytes, &want.bytes()),
                "frame {n} {stall:?}"
            );
        }
    }
}

// ---------------------------------------------------------------- registers

#[test]
fn registers_read_back_and_read_only_ones_ignore_writes() {
    let mut c = RtlCore::new().unwrap();
    // reset values, from the one register map (this build has the grid: CAPS.GRID set)
    for r in harrier_sim::regs::REGISTERS {
        assert_eq!(
            c.read_reg(r.offset).unwrap(),
            r.reset_in(true),
            "{} after reset",
            r.name
        );
    }
    // read-write registers read back what was written (only their fields)
    for r in harrier_sim::regs::REGISTERS {
        let wm = r.write_mask();
        if wm == 0 || r.name == "CONTROL" {
            continue;
        }
        for v in [0xFFFF_FFFFu32, 0x1234_5678, 0] {
            c.write_reg(r.offset, v).unwrap();
            assert_eq!(c.read_reg(r.offset).unwrap(), v & wm, "{}", r.name);
        }
    }
    // byte strobes
    c.write_reg(offsets::THRESHOLD, 0x1122_3344).unwrap();
    c.write_reg_strb(offsets::THRESHOLD, 0xAABB_CCDD, 0b0101)
        .unwrap();
    assert_eq!(c.read_reg(offsets::THRESHOLD).unwrap(), 0x11BB_33DD);
    // read-only registers ignore writes
    for r in harrier_sim::regs::REGISTERS {
        if r.write_mask() == 0 && r.clear_mask() == 0 {
            let before = c.read_reg(r.offset).unwrap();
            c.write_reg(r.offset, !before).unwrap();
            assert_eq!(
                c.read_reg(r.offset).unwrap(),
                before,
                "{} is read-only",
                r.name
            );
        }
    }
    // unmapped offsets read 0 and ignore writes, OKAY response
    for off in [0x44u32, 0x48, 0x100, 0x800, 0xFFC] {
        c.write_reg(off, 0xDEAD_BEEF).unwrap();
        assert_eq!(c.read_reg(off).unwrap(), 0, "unmapped {off:#x}");
    }
    // CONTROL: ENABLE and IRQ_EN read back; the pulse bits read 0
    c.write_reg(offsets::CONTROL, 0xF).unwrap();
    assert_eq!(c.read_reg(offsets::CONTROL).unwrap(), 0b11);
    c.write_reg(offsets::CONTROL, 0).unwrap();
    assert_eq!(c.read_reg(offsets::CONTROL).unwrap(), 0);
}

#[test]
fn done_irq_clear_counters_and_soft_reset() {
    let (w, h) = (32u32, 24u32);
    let cfg = Config::new(w, h).with_threshold(100);
    let px = noise(w, h, 3);
    let mut c = RtlCore::new().unwrap();
    c.configure(&cfg).unwrap();
    c.write_reg(offsets::CONTROL, 0b11).unwrap(); // ENABLE | IRQ_EN
    assert!(!c.irq());
    c.run_stream(&px, &Stall::NONE).unwrap();
    assert_eq!(c.read_reg(offsets::STATUS).unwrap() & 0b10, 0b10, "DONE");
    assert!(c.irq(), "irq = DONE & IRQ_EN");
    c.write_reg(offsets::STATUS, 0b10).unwrap();
    assert_eq!(
        c.read_reg(offsets::STATUS).unwrap() & 0b10,
        0,
        "DONE is write-1-to-clear"
    );
    assert!(!c.irq());
    // a short frame counts in SIZE_ERRORS; CLEAR_COUNTERS zeroes it and FRAMES
    c.run_stream(&px[..100], &Stall::NONE).unwrap();
    assert_eq!(c.read_reg(offsets::FRAMES).unwrap(), 2);
    assert_eq!(c.read_reg(offsets::SIZE_ERRORS).unwrap(), 1);
    c.write_reg(offsets::CONTROL, 0b1000 | 1).unwrap();
    assert_eq!(c.read_reg(offsets::FRAMES).unwrap(), 0);
    assert_eq!(c.read_reg(offsets::SIZE_ERRORS).unwrap(), 0);
    // the next frame carries frame number 0 again and is correct
    let run = c.run_stream(&px, &Stall::NONE).unwrap();
    assert!(same_except_cycles(
        &run.bytes,
        &model::run_stream(&px, &cfg, 0).bytes()
    ));
    // SOFT_RESET in the middle of a frame with ENABLE cleared (the driver's quiesce, which
    // then resets its DMAs): the frame is closed by an ABORTED end-of-frame record at once
    // (no drop to a TLAST that a disabled core could never take), and the next frame is
    // correct (the first half of a frame, its TLAST never sent)
    c.feed_beats(&px[..px.len() / 2], false).unwrap();
    assert_eq!(
        c.read_reg(offsets::STATUS).unwrap() & 1,
        1,
        "BUSY mid-frame"
    );
    c.write_reg(offsets::CONTROL, regs::bits::CONTROL_SOFT_RESET)
        .unwrap();
    let status = c.read_reg(offsets::STATUS).unwrap();
    assert_eq!(status & 1, 0, "SOFT_RESET closes the frame");
    assert_ne!(
        status & (u32::from(flags::ABORTED) << 2),
        0,
        "STATUS.ABORTED"
    );
    assert_eq!(
        c.read_reg(offsets::FRAMES).unwrap(),
        2,
        "the closing record counts"
    );
    c.write_reg(offsets::CONTROL, regs::bits::CONTROL_ENABLE)
        .unwrap();
    // the aborted frame's end-of-frame record comes first (the stream protocol; its corner
    // records went with the beats fed above), then the next frame
    let eof = c.read_output().unwrap();
    assert_eq!(eof.len(), 16, "one record, closed by TLAST");
    assert_eq!(eof[15], 0xEF, "an end-of-frame record");
    assert_eq!(u16::from_le_bytes([eof[12], eof[13]]), flags::ABORTED);
    assert_eq!(
        u32::from_le_bytes([eof[0], eof[1], eof[2], eof[3]]),
        1,
        "frame 1"
    );
    let run = c.run_stream(&px, &Stall::NONE).unwrap();
    assert!(same_except_cycles(
        &run.bytes,
        &model::run_stream(&px, &cfg, 2).bytes()
    ));
}

/// `streams` through a fresh core configured with `cfg`, under each stall, with SOFT_RESET
/// (ENABLE kept) written at 30 points from before the first frame to past its end; `check`
/// gets each run's transfers, decoded, and a label saying where the write landed.
fn with_soft_resets(
    cfg: &Config,
    streams: &[Vec<u8>],
    stalls: &[Stall],
    mut check: impl FnMut(&str, &[(&[u8], harrier_sim::record::FrameRecords)]),
) {
    let soft = regs::bits::CONTROL_ENABLE | regs::bits::CONTROL_SOFT_RESET;
    let frame = ideal_cycles(cfg.width, cfg.height, streams[0].len()) as u64;
    for stall in stalls {
        for k in 0..30u64 {
            let at = frame * k / 25 + k;
            let label = format!("SOFT_RESET at {at} {stall:?}");
            let mut core = RtlCore::new().unwrap();
            core.configure(cfg).unwrap();
            let refs: Vec<&[u8]> = streams.iter().map(|s| s.as_slice()).collect();
            let runs = core
                .run_streams_with_write(&refs, stall, Some((at, offsets::CONTROL, soft)))
                .unwrap_or_else(|e| panic!("{label}: {e:?}"));
            let frames: Vec<_> = runs
                .iter()
                .enumerate()
                .map(|(n, run)| {
                    let got = harrier_sim::decode_frame(&run.bytes)
                        .unwrap_or_else(|e| panic!("{label}: transfer {n} is not a frame: {e:?}"));
                    (run.bytes.as_slice(), got)
                })
                .collect();
            check(&label, &frames);
            let status = core.read_reg(offsets::STATUS).unwrap();
            assert_eq!(status & 1, 0, "{label}: not BUSY after the transfers");
        }
    }
}

/// SOFT_RESET at many points of a frame (before it, mid-record on m_axis under
/// backpressure, during the flush, after it), the input transfers sent on up to their
/// TLAST as a DMA would: every output transfer ends with a TLAST on a whole end-of-frame
/// record, an aborted frame's corner records are a prefix of the model's, its input is
/// dropped up to TLAST, and the next frame is bit-exact.
#[test]
fn soft_reset_keeps_the_stream_protocol() {
    let (w, h) = (64u32, 64u32);
    let cfg = Config::new(w, h).with_threshold(0);
    let streams = [noise(w, h, 61), noise(w, h, 62)];
    let want: Vec<_> = streams
        .iter()
        .enumerate()
        .map(|(n, s)| model::run_stream(s, &cfg, n as u32))
        .collect();
    assert!(
        want[0].corners.len() > 12,
        "enough records to cut: {}",
        want[0].corners.len()
    );
    let (mut aborted, mut whole) = (0, 0);
    let stalls = [
        Stall::NONE,
        Stall::random(20, 50, 9),
        Stall::random(0, 90, 10),
    ];
    with_soft_resets(&cfg, &streams, &stalls, |label, frames| {
        for (n, (bytes, got)) in frames.iter().enumerate() {
            if got.end.status & flags::ABORTED != 0 {
                aborted += 1;
                assert_eq!(got.end.frame, n as u32);
                assert_eq!(got.end.status & !flags::ABORTED, 0);
                assert_eq!(
                    got.corners[..],
                    want[n].corners[..got.corners.len()],
                    "{label}: transfer {n}: a prefix of the frame"
                );
            } else {
                whole += 1;
                assert!(
                    same_except_cycles(bytes, &want[n].bytes()),
                    "{label}: transfer {n}"
                );
            }
        }
    });
    assert!(
        aborted >= 40 && whole >= 60,
        "aborted {aborted}, whole {whole}"
    );
}

#[test]
fn the_runtime_entry_point_numbers_frames() {
    let (w, h) = (32u32, 24u32);
    let cfg = Config::new(w, h).with_threshold(100);
    for (n, seed) in [(0u32, 1u64), (1, 2), (5, 3), (2, 4)] {
        let px = noise(w, h, seed);
        let got = harrier_rtl::run_frame(&px, &cfg, n).unwrap();
        assert_eq!(got.end.frame, n);
        assert!(same_except_cycles(
            &got.bytes(),
            &model::run_stream(&px, &cfg, n).bytes()
        ));
        assert_eq!(got.detected, model::run_stream(&px, &cfg, n).detected);
    }
}

// ---------------------------------------------------------------- the per-cell grid

fn grid(cells: &str, k: u32) -> Option<harrier_sim::Grid> {
    Some(harrier_sim::Grid::parse(cells, k).unwrap())
}

#[test]
fn the_grid_is_bit_exact_over_sequences_as_its_thresholds_adapt() {
    // The build says it has the grid: CAPS.GRID (the default build's CAPS without it)
    assert_eq!(
        RtlCore::new().unwrap().read_reg(offsets::CAPS).unwrap(),
        regs::CAPS_VALUE | regs::CAPS_GRID
    );
    // A street-like photo cropped, noise and a checkerboard (every cell full, many
    // replacements), with grids of every shape and K; each sequence repeats frames so
    // that the cells' thresholds move (empty cells lower, crowded ones raise theirs).
    let imgs = images();
    let (_, iw, _, ip) = imgs.iter().find(|i| i.1 >= 200 && i.2 >= 120).unwrap();
    let photo = crop(ip, *iw, 0, 0, 200, 120);
    let (w, h) = (200u32, 120u32);
    let checker: Vec<u8> = (0..w * h)
        .map(|i| {
            if ((i % w) / 5 + (i / w) / 5) % 2 == 0 {
                30
            } else {
                220
            }
        })
        .collect();
    let mut frames = Vec::new();
    for (i, (cells, k)) in [
        ("8x6", 4),
        ("1x1", 8),
        ("16x16", 1),
        ("3x5", 2),
        ("16x1", 8),
    ]
    .into_iter()
    .enumerate()
    {
        let cfg = Config::new(w, h)
            .with_threshold([500, 2000, 100, 5000, 800][i])
            .with_grid(grid(cells, k));
        for rep in 0..3 {
            frames.push((photo.clone(), cfg));
            frames.push((
                if rep == 1 {
                    checker.clone()
                } else {
                    noise(w, h, 90 + rep)
                },
                cfg,
            ));
        }
    }
    // MAX_CORNERS below the kept count (OVERFLOW from the cap), 0, and a frame with no grid
    // between grid frames (the thresholds stay as they were adapted)
    let capped = Config::new(w, h)
        .with_threshold(500)
        .with_grid(grid("8x6", 4));
    frames.push((photo.clone(), capped.with_max_corners(7)));
    frames.push((photo.clone(), capped.with_max_corners(0)));
    frames.push((photo.clone(), Config::new(w, h).with_threshold(500)));
    frames.push((photo.clone(), capped));
    // short and long frames adapt too; a bad grid is BAD_CONFIG and changes nothing
    frames.push((photo[..5000].to_vec(), capped));
    let mut long = photo.clone();
    long.extend_from_slice(&photo[..300]);
    frames.push((long, capped));
    for bad in [("8x0", 4), ("17x2", 4), ("8x6", 0), ("8x6", 9)] {
        let (c, r) = bad.0.split_once('x').unwrap();
        let g = harrier_sim::Grid {
            cols: c.parse().unwrap(),
            rows: r.parse().unwrap(),
            per_cell: bad.1,
        };
        frames.push((photo.clone(), capped.with_grid(Some(g))));
    }
    frames.push((photo.clone(), capped));
    let kept = run_sequence(&frames, &Stall::NONE);
    assert!(
        kept > 1000,
        "the sequences kept {kept} corners: too few to test the grid"
    );
    run_sequence(&frames[..12], &Stall::random(30, 40, 300));
}

/// SOFT_RESET in grid frames: the bands go out as the frame streams, so an aborted frame
/// has sent the bands that were final, a prefix of the model's records, and its
/// end-of-frame record counts them; the next frame starts the thresholds again at
/// THRESHOLD (after a whole frame they adapt); every transfer is a whole frame.
#[test]
fn soft_reset_in_a_grid_frame_sends_the_bands_out_so_far() {
    // a photo whose sparse cells lower their thresholds after a frame: the second frame
    // differs with the first frame's thresholds and without them
    let imgs = images();
    let (_, iw, _, ip) = imgs.iter().find(|i| i.1 >= 200 && i.2 >= 120).unwrap();
    let (w, h) = (200u32, 120u32);
    let photo = crop(ip, *iw, 0, 0, w, h);
    let cfg = Config::new(w, h)
        .with_threshold(1000)
        .with_grid(grid("8x6", 4));
    let streams = [photo.clone(), photo];
    let mut state = harrier_sim::GridState::default();
    let first = model::run_stream_adaptive(&mut state, &streams[0], &cfg, 0);
    let adapted = model::run_stream_adaptive(&mut state, &streams[1], &cfg, 1);
    let fresh =
        model::run_stream_adaptive(&mut harrier_sim::GridState::default(), &streams[1], &cfg, 1);
    assert!(first.corners.len() >= 24, "{} records", first.corners.len());
    assert_ne!(adapted.corners, fresh.corners, "the thresholds must matter");
    let (mut cut, mut whole) = (0, 0);
    let stalls = [Stall::NONE, Stall::random(20, 50, 9)];
    with_soft_resets(&cfg, &streams, &stalls, |label, frames| {
        let mut first_aborted = false;
        for (n, (bytes, got)) in frames.iter().enumerate() {
            let want = match n {
                0 => &first,
                _ if first_aborted => &fresh,
                _ => &adapted,
            };
            if got.end.status & flags::ABORTED != 0 {
                first_aborted |= n == 0;
                assert_eq!(got.end.corners as usize, got.corners.len());
                assert_eq!(
                    got.corners[..],
                    want.corners[..got.corners.len()],
                    "{label}: transfer {n}: a prefix of the frame"
                );
                if !got.corners.is_empty() {
                    cut += 1;
                }
            } else {
                whole += 1;
                assert!(
                    same_except_cycles(bytes, &want.bytes()),
                    "{label}: transfer {n}"
                );
            }
        }
    });
    // some aborted frames had sent bands (records out before the frame's end)
    assert!(cut >= 5 && whole >= 30, "cut {cut}, whole {whole}");
}

/// A reset of one cycle in any cycle around a grid frame's end (its end-of-frame record
/// taken, the frame's settings stored as the thresholds' key): the next grid frame's
/// thresholds start at THRESHOLD, even one with the settings a reset leaves in the frame
/// controller (16x16, THRESHOLD 0, the grid the frame before had).
#[test]
fn a_one_cycle_reset_at_a_grid_frames_end_starts_the_thresholds_again() {
    // the first frame's cells adapt from a threshold no corner reaches (to 3/4 of it): with
    // those, the second frame would have no corner
    let first_cfg = Config::new(32, 32)
        .with_threshold(1 << 30)
        .with_grid(grid("8x6", 4));
    let first = noise(32, 32, 11);
    let second_cfg = Config::new(16, 16)
        .with_threshold(0)
        .with_grid(grid("8x6", 4));
    // (a 16x16 frame's corners can only be at 6..=9: a square's corner there)
    let second: Vec<u8> = (0..256)
        .map(|i| if i % 16 >= 8 && i / 16 >= 8 { 255 } else { 0 })
        .collect();
    let mut state = harrier_sim::GridState::default();
    let want = model::run_stream_adaptive(&mut state, &second, &second_cfg, 0);
    assert!(!want.corners.is_empty());
    // (one Verilated core at a time: the first is dropped before the next is made)
    let end = {
        let mut core = RtlCore::new().unwrap();
        core.configure(&first_cfg).unwrap();
        core.run_stream(&first, &Stall::NONE).unwrap().sim_cycles
    };
    for at in end - 40..end + 4 {
        let mut core = RtlCore::new().unwrap();
        core.configure(&first_cfg).unwrap();
        core.stream_then_reset(&first, at, 1);
        let got = core.run_frame(&second, &second_cfg, &Stall::NONE).unwrap();
        assert_eq!(
            got.corners, want.corners,
            "reset in cycle {at} (the end at {end})"
        );
        assert_eq!(got.detected, want.detected, "reset in cycle {at}");
    }
}

#[test]
fn the_grid_on_a_full_street_frame_and_frames_of_other_sizes_between() {
    // The case: 8x6 cells, 4 a cell, on a 1241x376 frame, then other sizes (each
    // change of size starts the thresholds again at THRESHOLD).
    let imgs = images();
    let (_, w, h, street) = imgs.iter().find(|i| i.0 == "wide_sail_1241x376").unwrap();
    let (w, h, street) = (*w, *h, street.clone());
    let cfg = Config::new(w, h)
        .with_threshold(2000)
        .with_grid(grid("8x6", 4));
    let small = Config::new(64, 48)
        .with_threshold(300)
        .with_grid(grid("4x4", 2));
    let frames = vec![
        (street.clone(), cfg),
        (noise(64, 48, 7), small),
        (street.clone(), cfg),
        (street.clone(), cfg),
        (
            noise(16, 16, 8),
            Config::new(16, 16).with_grid(grid("16x16", 8)),
        ),
    ];
    run_sequence(&frames, &Stall::NONE);
}
