//! Writes the vectors of hw/study/tb/lowrank: for kernels that are not separable, the quantised
//! low-rank taps ([`harrier_sim::kernel`]), a pixel stream (a crop of a shared photo and a
//! 0/255 checkerboard, the widest sums) and what `conv_factored` must output for every
//! slot, from the model.
//!   usage: cargo run -p harrier-sim --example conv_vectors -- OUTDIR
//! OUTDIR/NAME/{kernel.vh, pix.hex, expect.hex} for NAME in log7, deriv30, rand5.

use std::path::Path;

use harrier_sim::kernel::{factor, quantise, Kernel};

const WIDTH: usize = 64;
const PHOTO_ROWS: usize = 24;
const CHECK_ROWS: usize = 10;

fn main() {
    let out = std::env::args().nth(1).expect("usage: conv_vectors OUTDIR");
    let photo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/images/skimage_camera.png");
    let img = image::open(&photo)
        .expect("read the shared photo")
        .to_luma8();
    let mut pixels = Vec::with_capacity(WIDTH * (PHOTO_ROWS + CHECK_ROWS));
    for y in 0..PHOTO_ROWS {
        for x in 0..WIDTH {
            pixels.push(img.get_pixel(200 + x as u32, 100 + y as u32)[0]);
        }
    }
    for y in 0..CHECK_ROWS {
        for x in 0..WIDTH {
            pixels.push(if (x / 3 + y / 3) % 2 == 0 { 255 } else { 0 });
        }
    }
    // a full-rank 5x5 kernel (fixed pseudo-random values), for RANK = 4
    let rand5 = Kernel::new(
        (0..5)
            .map(|j| {
                (0..5)
                    .map(|k| {
                        let h = ((j * 5 + k) as u32 + 1).wrapping_mul(2_654_435_761);
                        f64::from(h >> 16) / 65536.0 - 0.5
                    })
                    .collect()
            })
            .collect(),
    )
    .expect("a valid kernel");
    let cases = [
        ("log7", Kernel::laplacian_of_gaussian(7, 1.2), 3),
        ("deriv30", Kernel::rotated_derivative(7, 1.5, 30.0), 2),
        ("rand5", rand5, 4),
    ];
    for (name, k, rank) in cases {
        let terms = factor(&k);
        let q = quantise(&k, &terms, rank, 12).expect("quantise");
        let n = q.side();
        let (u, v) = q.verilog();
        let dir = Path::new(&out).join(name);
        std::fs::create_dir_all(&dir).expect("create the vector directory");
        let vh = format!(
            "// written by `cargo run -p harrier-sim --example conv_vectors` ({name}: rank {rank}, \
             relative error {:.2e})\nlocalparam integer N = {n}, RANK = {rank}, TW = {}, W = {WIDTH}, \
             SLOTS = {};\nlocalparam [RANK*N*TW-1:0] U = {}, V = {};\n",
            q.error(&k),
            q.tw,
            pixels.len(),
            u,
            v
        );
        std::fs::write(dir.join("kernel.vh"), vh).expect("write kernel.vh");
        let pix: String = pixels.iter().map(|p| format!("{p:02x}\n")).collect();
        std::fs::write(dir.join("pix.hex"), pix).expect("write pix.hex");
        let expect: String = q
            .convolve(&pixels, WIDTH)
            .iter()
            .map(|o| match o {
                Some(v) => format!("{:012x}\n", (*v as u64) & ((1 << 48) - 1)),
                None => "xxxxxxxxxxxx\n".to_string(),
            })
            .collect();
        std::fs::write(dir.join("expect.hex"), expect).expect("write expect.hex");
        println!(
            "{name}: {n}x{n}, rank {rank}, error {:.3e}, {} slots",
            q.error(&k),
            pixels.len()
        );
    }
}
