//! Renders the corridor sequence (`harrier_runtime::corridor`) to a folder a VO front end or
//! `harrier run` reads: `NNNNNN.png` frames, `times.txt` (KITTI: seconds, one a line, at
//! 10 frames/s) and `poses.txt` (KITTI: the 3x4 world-from-camera `[R | c]`, row-major, one
//! a line).
//!
//! ```text
//! cargo run -p harrier-runtime --release --example corridor -- OUT_DIR [FRAMES] [WxH]
//! ```

use std::io::Write;
use std::path::PathBuf;

use harrier_runtime::corridor::{self, forward_path, Camera, Scene};
use harrier_runtime::frame::Frame;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = PathBuf::from(
        args.next()
            .ok_or("usage: corridor OUT_DIR [FRAMES] [WxH]")?,
    );
    let frames: usize = args.next().map_or(Ok(240), |a| a.parse())?;
    let (w, h) = match args.next() {
        Some(s) => {
            let (w, h) = s.split_once('x').ok_or("size: WxH")?;
            (w.parse()?, h.parse()?)
        }
        None => (640, 360),
    };
    let data = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/images/");
    let textures = corridor::TEXTURES
        .iter()
        .map(|n| Frame::load(&PathBuf::from(data).join(n)))
        .collect::<Result<Vec<_>, _>>()?;
    let scene = Scene::photo_corridor(Camera::with_fov(w, h, 70.0), &textures);
    std::fs::create_dir_all(&out)?;
    let mut times = std::fs::File::create(out.join("times.txt"))?;
    let mut poses = std::fs::File::create(out.join("poses.txt"))?;
    for (i, pose) in forward_path(frames, 0.1, 6.0).iter().enumerate() {
        let f = scene.render(pose);
        image::GrayImage::from_raw(f.width, f.height, f.pixels)
            .ok_or("frame size")?
            .save(out.join(format!("{i:06}.png")))?;
        writeln!(times, "{:.6e}", i as f64 / 10.0)?;
        writeln!(poses, "{}", pose.kitti_line())?;
    }
    eprintln!("corridor: {frames} frames of {w}x{h} in {}", out.display());
    Ok(())
}
