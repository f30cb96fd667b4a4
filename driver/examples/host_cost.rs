//! The host's work per frame on the device model, for counting under qemu-arm
//! (`scripts/host-cost-arm.sh` runs it with `scripts/qemu-plugin/insncount.c`, which
//! leaves out the model's own instructions: those between `harrier_model_enter` and
//! `harrier_model_leave`).
//!
//! ```text
//! host_cost RAW WIDTH HEIGHT FRAMES MODE      MODE: serial | pingpong | inplace
//! ```
//!
//! `RAW` holds WIDTH x HEIGHT 8-bit pixels. `serial` is one frame at a time
//! (`Core::run_frame_report`: the frame copied in), `pingpong` two in flight
//! (`Core::submit` / `complete`: copied in), `inplace` two in flight from a DMA-capable
//! source (the model's `device_write` stands for a camera's DMA into the input slot;
//! `Core::submit_in_place`: no copy). Prints one JSON line: the driver's counters per
//! frame over the frames after the first two (each buffer half's first use maintains
//! what an earlier owner may have left).

use std::time::Duration;

use harrier_driver::{Board, CoreOptions, CoreStats};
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
        return Err("usage: host_cost RAW WIDTH HEIGHT FRAMES serial|pingpong|inplace".into());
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
    let mut note = |i: u32, rep: &harrier_driver::FrameReport, st: CoreStats| {
        if i == 1 {
            base = Some(st);
        }
        if i >= 2 {
            corners += rep.records.corners.len();
            s2mm += rep.s2mm_bytes;
        }
    };
    match mode.as_str() {
        "serial" => {
            for i in 0..frames {
                let rep = core.run_frame_report(&px).map_err(|e| e.to_string())?;
                note(i, &rep, core.stats());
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
                note(i, &rep, core.stats());
                if i + 2 < frames {
                    submit(&mut core)?;
                }
            }
        }
        m => return Err(format!("mode {m:?}: serial, pingpong or inplace")),
    }
    let (a, b) = (base.expect("frames >= 3"), core.stats());
    let n = (frames - 2) as u64;
    let pl = model.pl_counters(0);
    println!(
        "{{\"mode\":\"{mode}\",\"frames\":{frames},\"counted_frames\":{n},\
         \"lines_cleaned_per_frame\":{},\"lines_invalidated_per_frame\":{},\
         \"user_copy_bytes_per_frame\":{},\"s2mm_bytes_per_frame\":{},\"corners_per_frame\":{},\
         \"frames_ok\":{},\"pl_frames\":{},\"violations\":{}}}",
        (b.lines.cleaned - a.lines.cleaned) / n,
        (b.lines.invalidated - a.lines.invalidated) / n,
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
