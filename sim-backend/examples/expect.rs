//! The model's output bytes for a stream, for test benches that are not written in Rust
//! (hw/cocotb): what `harrier_sim::model::run_stream` says the core must send.
//!
//! ```text
//! expect run WIDTH HEIGHT THRESHOLD K MAX_CORNERS FRAME < stream.bin > records.bin
//! expect gray IMAGE OUT.bin [X Y W H]     # 8-bit luma (as the co-simulation loads it), cropped;
//!                                         # prints "W H"
//! ```

use std::io::{Read, Write};
use std::process::exit;

fn fail(msg: &str) -> ! {
    eprintln!("expect: {msg}");
    exit(2)
}

fn num(s: &str) -> u32 {
    s.parse()
        .unwrap_or_else(|_| fail(&format!("not a number: {s:?}")))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("run") if args.len() == 7 => {
            let v: Vec<u32> = args[1..].iter().map(|a| num(a)).collect();
            let cfg = harrier_sim::Config {
                width: v[0],
                height: v[1],
                threshold: v[2],
                k: v[3],
                max_corners: v[4],
                locator: harrier_sim::Locator::Fit,
                grid: None,
            };
            let mut stream = Vec::new();
            std::io::stdin()
                .read_to_end(&mut stream)
                .unwrap_or_else(|e| fail(&format!("stdin: {e}")));
            let out = harrier_sim::model::run_stream(&stream, &cfg, v[5]);
            std::io::stdout()
                .write_all(&out.bytes())
                .unwrap_or_else(|e| fail(&format!("stdout: {e}")));
        }
        Some("gray") if args.len() == 3 || args.len() == 7 => {
            let img = image::open(&args[1])
                .unwrap_or_else(|e| fail(&format!("{}: {e}", args[1])))
                .to_luma8();
            let (x, y, w, h) = if args.len() == 7 {
                (num(&args[3]), num(&args[4]), num(&args[5]), num(&args[6]))
            } else {
                (0, 0, img.width(), img.height())
            };
            if x + w > img.width() || y + h > img.height() {
                fail(&format!(
                    "crop {x},{y} {w}x{h} outside {}x{}",
                    img.width(),
                    img.height()
                ));
            }
            let crop = image::imageops::crop_imm(&img, x, y, w, h).to_image();
            std::fs::write(&args[2], crop.as_raw())
                .unwrap_or_else(|e| fail(&format!("{}: {e}", args[2])));
            println!("{w} {h}");
        }
        _ => fail(
            "usage: expect run W H THRESHOLD K MAX_CORNERS FRAME | expect gray IMAGE OUT [X Y W H]",
        ),
    }
}
