//! Frames shared by the model's tests (`mod frames;` in each test file).

/// A `w`x`h` frame whose pixel (x, y) is `f(x, y)`.
pub fn frame(w: usize, h: usize, f: impl Fn(usize, usize) -> u8) -> Vec<u8> {
    (0..w * h).map(|i| f(i % w, i / w)).collect()
}

/// Frames chosen to push every stage to its extreme: saturated checkerboards at several
/// scales, lone bright and dark pixels, maximum-contrast edges and corners.
pub fn worst_case_frames() -> Vec<(String, usize, usize, Vec<u8>)> {
    let (w, h) = (96, 80);
    let mut v = Vec::new();
    for s in [1, 2, 3, 4, 5, 7, 8, 13] {
        v.push((
            format!("checker {s}"),
            w,
            h,
            frame(w, h, |x, y| if (x / s + y / s) % 2 == 0 { 255 } else { 0 }),
        ));
    }
    v.push((
        "impulse".into(),
        w,
        h,
        frame(w, h, |x, y| if (x, y) == (40, 40) { 255 } else { 0 }),
    ));
    v.push((
        "dark impulse".into(),
        w,
        h,
        frame(w, h, |x, y| if (x, y) == (40, 40) { 0 } else { 255 }),
    ));
    v.push((
        "impulse grid".into(),
        w,
        h,
        frame(w, h, |x, y| if x % 6 == 0 && y % 6 == 0 { 255 } else { 0 }),
    ));
    v.push((
        "vertical edge".into(),
        w,
        h,
        frame(w, h, |x, _| if x >= 48 { 255 } else { 0 }),
    ));
    v.push((
        "diagonal edge".into(),
        w,
        h,
        frame(w, h, |x, y| if x > y { 255 } else { 0 }),
    ));
    v.push((
        "quadrant".into(),
        w,
        h,
        frame(w, h, |x, y| if x >= 48 && y >= 40 { 255 } else { 0 }),
    ));
    v.push((
        "cross".into(),
        w,
        h,
        frame(w, h, |x, y| if (x >= 48) ^ (y >= 40) { 255 } else { 0 }),
    ));
    v.push((
        "stripes".into(),
        w,
        h,
        frame(w, h, |x, _| if (x / 3) % 2 == 0 { 255 } else { 0 }),
    ));
    v.push((
        "smallest".into(),
        16,
        16,
        frame(16, 16, |x, y| if x >= 8 && y >= 8 { 255 } else { 0 }),
    ));
    v.push((
        "widest".into(),
        2048,
        16,
        frame(
            2048,
            16,
            |x, y| if (x / 4 + y / 4) % 2 == 0 { 255 } else { 0 },
        ),
    ));
    v
}
