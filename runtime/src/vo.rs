//! What a visual-odometry consumer wants on top of the raw corner list: a maximum count,
//! a per-bucket cap (libviso2 keeps 2 per 50x50 px bucket), and a threshold that adapts
//! from frame to frame toward a target count.

use std::collections::{HashMap, VecDeque};
use std::sync::{Condvar, Mutex};

use crate::detection::Detection;

/// Per-frame corner selection, applied on the core's worker thread.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Selection {
    /// Keep at most this many corners (the strongest).
    pub max_corners: Option<usize>,
    /// Keep at most `per_bucket` corners (the strongest) in each `width x height` bucket.
    pub bucket: Option<Bucket>,
}

/// A libviso2-style bucket grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bucket {
    /// Bucket width in pixels.
    pub width: u32,
    /// Bucket height in pixels.
    pub height: u32,
    /// Corners kept per bucket.
    pub per_bucket: usize,
}

impl Bucket {
    /// Parses `WxH:N`, e.g. `50x50:2`.
    pub fn parse(s: &str) -> Option<Bucket> {
        let (size, n) = s.split_once(':')?;
        let (w, h) = size.split_once('x')?;
        let b = Bucket {
            width: w.trim().parse().ok()?,
            height: h.trim().parse().ok()?,
            per_bucket: n.trim().parse().ok()?,
        };
        (b.width > 0 && b.height > 0).then_some(b)
    }
}

impl Selection {
    /// Nothing selected away.
    pub fn is_identity(&self) -> bool {
        self.max_corners.is_none() && self.bucket.is_none()
    }

    /// Applies the caps. The kept corners stay in raster order; ties in score keep the
    /// earlier corner (so the result is deterministic). `frame.corners` and `overflow`
    /// still describe the hardware list.
    pub fn apply(&self, det: &mut Detection) {
        if self.is_identity() {
            return;
        }
        // Indices sorted by score, strongest first, raster order among equals.
        let mut order: Vec<usize> = (0..det.corners.len()).collect();
        order.sort_by(|&a, &b| {
            det.corners[b]
                .score
                .total_cmp(&det.corners[a].score)
                .then(a.cmp(&b))
        });
        if let Some(b) = self.bucket {
            let mut count: HashMap<(i64, i64), usize> = HashMap::new();
            order.retain(|&i| {
                let c = &det.corners[i];
                let key = (
                    (c.x.round() as i64).div_euclid(b.width as i64),
                    (c.y.round() as i64).div_euclid(b.height as i64),
                );
                let n = count.entry(key).or_insert(0);
                *n += 1;
                *n <= b.per_bucket
            });
        }
        if let Some(m) = self.max_corners {
            order.truncate(m);
        }
        order.sort_unstable();
        det.corners = order.iter().map(|&i| det.corners[i]).collect();
    }
}

/// Settings of the adaptive threshold.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptiveConfig {
    /// The corner count (before any cap) to steer toward.
    pub target: u32,
    /// How hard to steer: the threshold is multiplied by `(count / target)^gain`,
    /// limited to a factor of 2 either way per frame.
    pub gain: f64,
    /// Lowest threshold.
    pub min: u32,
    /// Highest threshold.
    pub max: u32,
    /// Frame `n` uses the threshold learnt from frames up to `n - lag`, so the result does
    /// not depend on timing (the same output for any thread count) while `lag` frames are
    /// in flight.
    pub lag: u64,
}

impl Default for AdaptiveConfig {
    fn default() -> Self {
        AdaptiveConfig {
            target: 500,
            gain: 0.5,
            min: 100,
            max: 50_000_000,
            lag: 8,
        }
    }
}

impl AdaptiveConfig {
    /// The next threshold after a frame with `count` corners at `threshold`.
    pub fn step(&self, threshold: u32, count: u32) -> u32 {
        let ratio = (count.max(1) as f64 / self.target.max(1) as f64).powf(self.gain);
        let next = threshold as f64 * ratio.clamp(0.5, 2.0);
        (next.round() as u32).clamp(self.min, self.max)
    }
}

#[derive(Debug)]
struct Camera {
    /// Threshold after observing frames `0..=base + i`, for the `i`th entry.
    after: VecDeque<u32>,
    /// Ticket of `after[0]`.
    base: u64,
    /// Tickets observed (in order).
    observed: u64,
}

/// The adaptive threshold: per camera, steered from the results, deterministic in the
/// frame index (see [`AdaptiveConfig::lag`]).
#[derive(Debug)]
pub struct AdaptiveThreshold {
    cfg: AdaptiveConfig,
    initial: u32,
    cams: Mutex<HashMap<u32, Camera>>,
    changed: Condvar,
}

impl AdaptiveThreshold {
    /// Starts every camera at `initial`.
    pub fn new(cfg: AdaptiveConfig, initial: u32) -> Self {
        AdaptiveThreshold {
            cfg,
            initial: initial.clamp(cfg.min, cfg.max),
            cams: Mutex::new(HashMap::new()),
            changed: Condvar::new(),
        }
    }

    /// The settings.
    pub fn config(&self) -> &AdaptiveConfig {
        &self.cfg
    }

    /// The threshold for the `ticket`th frame of `camera`: waits until frame
    /// `ticket - lag` has been observed (or the controller is closed).
    pub fn threshold_for(&self, camera: u32, ticket: u64) -> u32 {
        let lag = self.cfg.lag.max(1);
        if ticket < lag {
            return self.initial;
        }
        let need = ticket - lag; // the last frame whose result counts
        let mut cams = self.cams.lock().expect("adaptive lock");
        loop {
            if let Some(c) = cams.get(&camera) {
                if c.observed > need {
                    let i = need.saturating_sub(c.base) as usize;
                    return c.after.get(i).copied().unwrap_or(self.initial);
                }
            }
            cams = self.changed.wait(cams).expect("adaptive lock");
        }
    }

    /// Records the result of the next frame of `camera` (in order): `Some(count)` of
    /// corners found at `threshold`, or `None` for a frame with no result (dropped).
    pub fn observe(&self, camera: u32, threshold: u32, count: Option<u32>) {
        let mut cams = self.cams.lock().expect("adaptive lock");
        let initial = self.initial;
        let c = cams.entry(camera).or_insert_with(|| Camera {
            after: VecDeque::new(),
            base: 0,
            observed: 0,
        });
        let prev = c.after.back().copied().unwrap_or(initial);
        let next = match count {
            Some(n) => self.cfg.step(threshold, n),
            None => prev,
        };
        c.after.push_back(next);
        c.observed += 1;
        let keep = (self.cfg.lag as usize + 2) * 4;
        while c.after.len() > keep {
            c.after.pop_front();
            c.base += 1;
        }
        drop(cams);
        self.changed.notify_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detection::{Corner, FrameInfo};

    fn det(corners: &[(f64, f64, f64)]) -> Detection {
        Detection {
            width: 200,
            height: 100,
            backend: "sim".into(),
            corners: corners
                .iter()
                .map(|&(x, y, score)| Corner { x, y, score })
                .collect(),
            overflow: false,
            frame: FrameInfo::from_end(
                &harrier_sim::EndOfFrame {
                    frame: 0,
                    corners: corners.len() as u32,
                    cycles: 0,
                    status: 0,
                },
                corners.len() as u32,
            ),
        }
    }

    #[test]
    fn bucket_keeps_the_strongest_per_bucket_in_raster_order() {
        let mut d = det(&[
            (1.0, 1.0, 10.0),
            (2.0, 1.0, 30.0),
            (3.0, 2.0, 20.0),
            (60.0, 1.0, 5.0),
            (10.0, 60.0, 7.0),
        ]);
        Selection {
            max_corners: None,
            bucket: Some(Bucket::parse("50x50:2").unwrap()),
        }
        .apply(&mut d);
        let xs: Vec<f64> = d.corners.iter().map(|c| c.x).collect();
        assert_eq!(xs, vec![2.0, 3.0, 60.0, 10.0]);
        Selection {
            max_corners: Some(2),
            bucket: None,
        }
        .apply(&mut d);
        let xs: Vec<f64> = d.corners.iter().map(|c| c.x).collect();
        assert_eq!(xs, vec![2.0, 3.0]);
    }

    #[test]
    fn adaptive_steers_toward_target_and_is_lagged() {
        let a = AdaptiveThreshold::new(
            AdaptiveConfig {
                target: 100,
                lag: 2,
                ..Default::default()
            },
            1000,
        );
        assert_eq!(a.threshold_for(0, 0), 1000);
        assert_eq!(a.threshold_for(0, 1), 1000);
        a.observe(0, 1000, Some(400)); // too many: raise
        assert_eq!(a.threshold_for(0, 2), 2000);
        a.observe(0, 1000, Some(100));
        assert_eq!(a.threshold_for(0, 3), 1000);
        a.observe(0, 2000, None);
        assert_eq!(a.threshold_for(0, 4), 1000);
        // Another camera is independent.
        assert_eq!(a.threshold_for(1, 0), 1000);
    }
}
