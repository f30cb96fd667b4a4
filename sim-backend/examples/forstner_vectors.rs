//! Writes the vectors of hw/study/tb/forstner: one pixel stream of frames of one width
//! stacked (crops of twelve of the shared photos and adversarial patterns: 0/255 checkerboards and
//! stripes, impulses, max-contrast edges and corners, half-planes of stripes for the moments'
//! extremes) and, for every slot that is the centre of an interior 9x9 window of its frame,
//! the five Förstner sums from the model's own [`locator::sums_at`] (every other slot 0).
//!   usage: cargo run -p harrier-sim --example forstner_vectors -- OUTDIR
//! OUTDIR/{vectors.vh, pix.hex, expect.hex}: expect.hex has one 168-bit word a slot,
//! `{1, r2 (s35), r1 (s35), c (u32), b (s33), a (u32)}`, a in the low bits, the top bit
//! set where the slot centres an interior window (all 0 elsewhere).

use std::path::Path;

use harrier_sim::locator::{self, Sums};

const WIDTH: usize = 72;
const CROP_ROWS: usize = 40;
const PATTERN_ROWS: usize = 20;

/// One frame: its name and its pixels (WIDTH wide).
struct Frame {
    name: String,
    pixels: Vec<u8>,
}

fn pattern(name: &str, rows: usize, f: impl Fn(usize, usize) -> u8) -> Frame {
    let mut pixels = Vec::with_capacity(WIDTH * rows);
    for y in 0..rows {
        for x in 0..WIDTH {
            pixels.push(f(x, y));
        }
    }
    Frame {
        name: name.to_string(),
        pixels,
    }
}

/// The fields (value, bits) packed from bit 0 up, as 42 hex digits (168 bits, the top one 1:
/// the slot centres an interior window).
fn pack(fields: &[(i64, u32)]) -> String {
    let mut bits = Vec::with_capacity(168);
    for &(v, n) in fields {
        bits.extend((0..n).map(|i| (v >> i) & 1 == 1));
    }
    assert_eq!(bits.len(), 167);
    bits.push(true);
    bits.chunks(4)
        .rev()
        .map(|d| {
            let h = d.iter().rev().fold(0u32, |h, &b| 2 * h + b as u32);
            char::from_digit(h, 16).expect("a hex digit")
        })
        .collect()
}

fn main() {
    let out = std::env::args()
        .nth(1)
        .expect("usage: forstner_vectors OUTDIR");
    let images = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/images");
    let mut frames = Vec::new();
    // crops of real photos (the top-left corner of each crop)
    for (file, x0, y0) in [
        ("skimage_camera.png", 200, 100),
        ("skimage_astronaut.png", 180, 60),
        ("skimage_brick.png", 50, 300),
        ("skimage_checkerboard.png", 10, 20),
        ("skimage_coins.png", 120, 90),
        ("sporco_barbara.png", 300, 250),
        ("scipy_ascent.png", 240, 180),
        ("scipy_face.png", 400, 300),
        ("skimage_text.png", 100, 40),
        ("skimage_rocket.png", 200, 150),
        ("sklearn_china.png", 250, 120),
        ("wide_sail_1241x376.png", 600, 160),
    ] {
        let img = image::open(images.join(file))
            .unwrap_or_else(|e| panic!("read {file}: {e}"))
            .to_luma8();
        frames.push(pattern(file, CROP_ROWS, |x, y| {
            img.get_pixel((x0 + x) as u32, (y0 + y) as u32)[0]
        }));
    }
    let hi = |b: bool| if b { 255u8 } else { 0 };
    // 0/255 checkerboards: cells of 1..=4 px
    for cell in 1..=4 {
        frames.push(pattern(
            &format!("checkerboard {cell} px"),
            PATTERN_ROWS,
            |x, y| hi((x / cell + y / cell) % 2 == 0),
        ));
    }
    // period-4 stripes 0 0 255 255: |gx| (|gy|) = 1020 on every pixel, the largest a (c)
    let stripe = |t: usize| hi(t % 4 >= 2);
    frames.push(pattern("stripes along x", PATTERN_ROWS, |x, _| stripe(x)));
    frames.push(pattern("stripes along y", PATTERN_ROWS, |_, y| stripe(y)));
    frames.push(pattern(
        "stripes along x and y (xor)",
        PATTERN_ROWS,
        |x, y| hi((x % 4 >= 2) ^ (y % 4 >= 2)),
    ));
    frames.push(pattern("diagonal stripes", PATTERN_ROWS, |x, y| {
        stripe(x + y)
    }));
    frames.push(pattern("anti-diagonal stripes", PATTERN_ROWS, |x, y| {
        stripe(x + 3 * WIDTH - y)
    }));
    // half-planes of stripes: the gradient on one side of the window only, the moments'
    // extremes (r1, r2 of either sign)
    frames.push(pattern("stripes right of x = 36", PATTERN_ROWS, |x, _| {
        if x >= 36 {
            stripe(x)
        } else {
            0
        }
    }));
    frames.push(pattern("stripes left of x = 36", PATTERN_ROWS, |x, _| {
        if x < 36 {
            stripe(x)
        } else {
            255
        }
    }));
    frames.push(pattern("stripes below y = 10", PATTERN_ROWS, |x, y| {
        if y >= 10 {
            stripe(y)
        } else {
            hi(x % 2 == 0)
        }
    }));
    frames.push(pattern(
        "xor stripes in one quadrant",
        PATTERN_ROWS,
        |x, y| {
            if x >= 36 && y >= 10 {
                hi((x % 4 >= 2) ^ (y % 4 >= 2))
            } else {
                0
            }
        },
    ));
    // impulses: single pixels against a flat background, both ways
    frames.push(pattern("impulses 255 on 0", PATTERN_ROWS, |x, y| {
        hi(x % 11 == 5 && y % 7 == 3)
    }));
    frames.push(pattern("impulses 0 on 255", PATTERN_ROWS, |x, y| {
        hi(!(x % 13 == 6 && y % 9 == 4))
    }));
    // max-contrast edges and corners
    frames.push(pattern("vertical edges", PATTERN_ROWS, |x, _| {
        hi(x % 24 >= 12)
    }));
    frames.push(pattern("horizontal edges", PATTERN_ROWS, |_, y| {
        hi(y % 12 >= 6)
    }));
    frames.push(pattern("diagonal edge", PATTERN_ROWS, |x, y| {
        hi(x > 2 * y + 10)
    }));
    frames.push(pattern("L corners", PATTERN_ROWS, |x, y| {
        hi(x % 18 >= 9 && y >= 10)
    }));
    // flat frames (every sum 0) and random binary pixels
    frames.push(pattern("all 255", PATTERN_ROWS, |_, _| 255));
    frames.push(pattern("all 0", PATTERN_ROWS, |_, _| 0));
    let mut s = 0x9e37_79b9u32;
    let noise: Vec<u8> = (0..WIDTH * PATTERN_ROWS)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            hi(s >> 31 != 0)
        })
        .collect();
    frames.push(pattern("random 0/255", PATTERN_ROWS, |x, y| {
        noise[y * WIDTH + x]
    }));

    // the stream and, per slot, the model's sums where the slot centres an interior window
    let m = locator::MARGIN;
    let mut pix = String::new();
    let mut expect = String::new();
    let (mut slots, mut windows) = (0usize, 0usize);
    let (mut lo, mut hi_s) = ([i64::MAX; 5], [i64::MIN; 5]);
    for f in &frames {
        let rows = f.pixels.len() / WIDTH;
        let mut n = 0;
        for y in 0..rows {
            for x in 0..WIDTH {
                pix.push_str(&format!("{:02x}\n", f.pixels[y * WIDTH + x]));
                if (m..WIDTH - m).contains(&x) && (m..rows - m).contains(&y) {
                    let Sums { a, b, c, r1, r2 } =
                        locator::sums_at(&f.pixels, WIDTH, y * WIDTH + x);
                    for (k, v) in [a, b, c, r1, r2].into_iter().enumerate() {
                        lo[k] = lo[k].min(v);
                        hi_s[k] = hi_s[k].max(v);
                    }
                    expect.push_str(&pack(&[(a, 32), (b, 33), (c, 32), (r1, 35), (r2, 35)]));
                    expect.push('\n');
                    n += 1;
                } else {
                    expect.push_str(&"0".repeat(42));
                    expect.push('\n');
                }
                slots += 1;
            }
        }
        windows += n;
        println!("{:32} {WIDTH}x{rows}: {n} windows", f.name);
    }
    let names = ["a", "b", "c", "r1", "r2"];
    for k in 0..5 {
        println!("{:>2}: {} ..= {}", names[k], lo[k], hi_s[k]);
    }
    println!(
        "{} frames, {slots} slots, {windows} interior windows",
        frames.len()
    );
    let dir = Path::new(&out);
    std::fs::create_dir_all(dir).expect("create the vector directory");
    let vh = format!(
        "// written by `cargo run -p harrier-sim --example forstner_vectors`\n\
         localparam integer W = {WIDTH}, SLOTS = {slots}, WINDOWS = {windows}, FRAMES = {};\n",
        frames.len()
    );
    std::fs::write(dir.join("vectors.vh"), vh).expect("write vectors.vh");
    std::fs::write(dir.join("pix.hex"), pix).expect("write pix.hex");
    std::fs::write(dir.join("expect.hex"), expect).expect("write expect.hex");
}
