//! The host's work per frame on the device model, for counting under qemu-arm
//! (`scripts/host-cost-arm.sh` runs it with `scripts/qemu-plugin/insncount.c`, which
//! leaves out the model's own instructions: those between `harrier_model_enter` and
//! `harrier_model_leave`).
//!
//! ```text
//! host_cost RAW WIDTH HEIGHT FRAMES MODE      MODE: serial | pingpong | inplace | capture
//! ```
//!
//! `RAW` holds WIDTH x HEIGHT 8-bit pixels. `serial` is one frame at a time
//! (`Core::run_frame_report`: the frame copied in), `pingpong` two in flight
//! (`Core::submit` / `complete`: copied in), `inplace` two in flight from a DMA-capable
//! source (the model's `device_write` stands for a camera's DMA into the input slot;
//! `Core::submit_in_place`: no copy), `capture` two in flight from a camera's capture
//! buffer (`harrier-capture`, the path of `harrier run --input v4l2:DEV:GREY@harrier-capture`:
//! the frame lent with `DmaBuffer::lend_written`, which cleans it whole, and
//! `Core::submit_from`; its lines are counted with the core's). Prints one JSON line: the
//! driver's counters per
//! frame over the frames after the first two (each buffer half's first use maintains
//! what an earlier owner may have left).

use std::time::Duration;

use std::collections::VecDeque;

use harrier_driver::{Board, CacheLines, CoreOptions, CoreStats, DmaBuffer, Platform};
use harrier_sim::Config;

fn main() {
    if let Err(e) = run() {
        eprintln!("host_cost: {e}");
        std::process::exit(2);
    }
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [raw, w, h, frames, mode] = &args[..] else {
        return Err(
            "usage: host_cost RAW WIDTH HEIGHT FRAMES serial|pingpong|inplace|capture".into(),
        );
    };
    let num = |s: &str, what: &str| -> Result<u32, String> {
        s.parse()
            .map_err(|_| format!("{what} {s:?} is not a number"))
    };
    let (w, h, frames) = (num(w, "WIDTH")?, num(h, "HEIGHT")?, num(frames, "FRAMES")?);
    if frames < 3 {
        return Err("FRAMES must be at least 3 (the first two are not counted)".into());
    }
    let px = std::fs::read(raw).map_err(|e| format!("{raw}: {e}"))?;
    if px.len() != (w * h) as usize {
        return Err(format!("{raw}: {} bytes, not {w} x {h}", px.len()));
    }
    let opts = CoreOptions {
        timeout: Duration::from_secs(30),
        ..CoreOptions::default()
    };
    let (mut board, model) = Board::open_model_with(1, opts).map_err(|e| e.to_string())?;
    // The model's DMA takes no model time: the host never sleeps on it, so what is
    // counted is the same from run to run.
    model.set_latency(0, Duration::ZERO);
    let mut core = board.take_core(0).map_err(|e| e.to_string())?;
    let cfg = Config::new(w, h);
    core.configure(&cfg).map_err(|e| e.to_string())?;
    let mut corners = 0usize;
    let mut s2mm = 0usize;
    let mut base: Option<CoreStats> = None;
    // The capture buffer's lines, counted by its own DmaBuffer (capture mode).
    let mut capture_base = CacheLines::default();
    let mut capture_lines = CacheLines::default();
    let mut note = |i: u32, rep: &harrier_driver::FrameReport, st: CoreStats, cap: CacheLines| {
        if i == 1 {
            base = Some(st);
            capture_base = cap;
        }
        capture_lines = cap;
        if i >= 2 {
            corners += rep.records.corners.len();
            s2mm += rep.s2mm_bytes;
        }
    };
    match mode.as_str() {
        "serial" => {
            for i in 0..frames {
                let rep = core.run_frame_report(&px).map_err(|e| e.to_string())?;
                note(i, &rep, core.stats(), CacheLines::default());
            }
        }
        "pingpong" | "inplace" => {
            let inplace = mode == "inplace";
            let submit = |core: &mut harrier_driver::Core| -> Result<(), String> {
                if inplace {
                    let (buf, off, _, _) = core.next_input().map_err(|e| e.to_string())?;
                    model
                        .device_write(&buf, off, &px)
                        .map_err(|e| e.to_string())?;
                    core.submit_in_place(px.len()).map(|_| ())
                } else {
                    core.submit(&px).map(|_| ())
                }
                .map_err(|e| e.to_string())
            };
            submit(&mut core)?;
            submit(&mut core)?;
            for i in 0..frames {
                let rep = core.complete().map_err(|e| e.to_string())?;
                note(i, &rep, core.stats(), CacheLines::default());
                if i + 2 < frames {
                    submit(&mut core)?;
                }
            }
        }
        "capture" => {
            const SLOTS: usize = 3;
            let stride = px.len().div_ceil(4096) * 4096;
            model
                .add_buffer("harrier-capture", SLOTS * stride)
                .map_err(|e| e.to_string())?;
            let mem = model
                .open_buffer("harrier-capture")
                .map_err(|e| e.to_string())?;
            let mut capture = DmaBuffer::new(mem);
            let mut lent = VecDeque::new();
            let mut next = 0usize;
            let mut submit =
                |core: &mut harrier_driver::Core,
                 capture: &mut DmaBuffer|
                 -> Result<(harrier_driver::LentRange, CacheLines), String> {
                    // The camera's DMA writes the slot (no CPU cache line involved).
                    let off = next % SLOTS * stride;
                    next += 1;
                    model
                        .device_write("harrier-capture", off, &px)
                        .map_err(|e| e.to_string())?;
                    let l0 = capture.lines();
                    let range = capture
                        .lend_written(off, px.len())
                        .map_err(|e| e.to_string())?;
                    core.submit_from(&range).map_err(|e| e.to_string())?;
                    // The lines this frame's lend maintained: counted when it completes, as
                    // the core counts its own.
                    Ok((range, capture.lines().since(l0)))
                };
            let mut done_lines = CacheLines::default();
            lent.push_back(submit(&mut core, &mut capture)?);
            lent.push_back(submit(&mut core, &mut capture)?);
            for i in 0..frames {
                let rep = core.complete().map_err(|e| e.to_string())?;
                let (done, lines) = lent.pop_front().expect("a frame lent");
                capture.reclaim_range(done, 0).map_err(|e| e.to_string())?;
                done_lines += lines;
                note(i, &rep, core.stats(), done_lines);
                if i + 2 < frames {
                    lent.push_back(submit(&mut core, &mut capture)?);
                }
            }
        }
        m => return Err(format!("mode {m:?}: serial, pingpong, inplace or capture")),
    }
    let (a, b) = (base.expect("frames >= 3"), core.stats());
    let n = (frames - 2) as u64;
    let pl = model.pl_counters(0);
    println!(
        "{{\"mode\":\"{mode}\",\"frames\":{frames},\"counted_frames\":{n},\
         \"lines_cleaned_per_frame\":{},\"lines_invalidated_per_frame\":{},\
         \"user_copy_bytes_per_frame\":{},\"s2mm_bytes_per_frame\":{},\"corners_per_frame\":{},\
         \"frames_ok\":{},\"pl_frames\":{},\"violations\":{}}}",
        (b.lines.cleaned - a.lines.cleaned + capture_lines.cleaned - capture_base.cleaned) / n,
        (b.lines.invalidated - a.lines.invalidated + capture_lines.invalidated
            - capture_base.invalidated)
            / n,
        (b.copied_bytes - a.copied_bytes) / n,
        s2mm as u64 / n,
        corners as u64 / n,
        b.frames_ok,
        pl.frames,
        model.violations().len(),
    );
    if !model.violations().is_empty() {
        return Err(format!(
            "cache-maintenance violations: {:?}",
            model.violations()
        ));
    }
    Ok(())
}
