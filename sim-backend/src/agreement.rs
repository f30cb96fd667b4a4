//! How closely the fixed-point model follows the float reference on a frame: the
//! measure behind the width choices in SPEC.md §7.

use std::collections::HashMap;

use crate::reference::{self, FloatCorner};
use crate::{model, Config};

/// Agreement of the model with the float reference on one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Agreement {
    /// Corners the model found.
    pub fixed: usize,
    /// Corners the float reference found.
    pub float: usize,
    /// Corners at the same integer pixel in both.
    pub matched: usize,
    /// Largest sub-pixel distance between matched corners, px.
    pub max_subpixel_error: f64,
    /// Mean sub-pixel distance between matched corners, px.
    pub mean_subpixel_error: f64,
}

impl Agreement {
    /// Share of the model's corners that the float reference has too.
    pub fn fixed_in_float(&self) -> f64 {
        ratio(self.matched, self.fixed)
    }

    /// Share of the float reference's corners that the model has too.
    pub fn float_in_fixed(&self) -> f64 {
        ratio(self.matched, self.float)
    }

    /// The worse of the two shares.
    pub fn both_ways(&self) -> f64 {
        self.fixed_in_float().min(self.float_in_fixed())
    }
}

fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 {
        1.0
    } else {
        a as f64 / b as f64
    }
}

/// Runs both pipelines on `pixels` with the same settings (no corner cap) and compares them.
pub fn measure(pixels: &[u8], cfg: &Config) -> Agreement {
    let st = model::stages(pixels, cfg);
    let fixed = model::corners_of(&st);
    let float = reference::detect(
        pixels,
        cfg.width as usize,
        cfg.height as usize,
        cfg.threshold as f64,
        cfg.k as f64 / 65536.0,
    );
    let by_pixel: HashMap<(usize, usize), &FloatCorner> =
        float.iter().map(|c| ((c.xi, c.yi), c)).collect();
    let (mut matched, mut max_e, mut sum_e) = (0usize, 0f64, 0f64);
    for c in &fixed {
        if let Some(f) = by_pixel.get(&(c.x as usize, c.y as usize)) {
            matched += 1;
            let e = (c.x_subpixel() - f.x).hypot(c.y_subpixel() - f.y);
            max_e = max_e.max(e);
            sum_e += e;
        }
    }
    Agreement {
        fixed: fixed.len(),
        float: float.len(),
        matched,
        max_subpixel_error: max_e,
        mean_subpixel_error: if matched == 0 {
            0.0
        } else {
            sum_e / matched as f64
        },
    }
}
