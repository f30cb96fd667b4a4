//! Per-cell selection (issue 20, hw/SPEC.md §5b): corners spread over the image, not the
//! first `MAX_CORNERS` in scan order.
//!
//! The frame is cut into `cols x rows` cells of `⌈W/cols⌉ x ⌈H/rows⌉` pixels (the last
//! column and row of cells may be narrower). Each cell has its own threshold and keeps
//! its strongest `per_cell` corners as the frame streams:
//!
//! - **Gate.** A local maximum of the score (§5's NMS) is a candidate of the cell that holds
//!   its NMS pixel when its score is strictly above that cell's threshold.
//! - **Keep.** A candidate belongs to the cell that holds its fit record's pixel `(x, y)`. The
//!   cell's `per_cell` slots fill in order; when they are full, a candidate whose score is
//!   strictly above the lowest kept score replaces it (the lowest slot index among equal
//!   scores), so of equal scores the earliest in raster order stays.
//! - **Out.** Records leave band by band (a band is a row of cells), cell by cell from the
//!   left, each cell's slots in slot order; `MAX_CORNERS` still caps the stream, and
//!   DETECTED counts the candidates.
//! - **Förstner.** With `locator = forstner` the cells keep the fit's records as above; the
//!   locator then moves each kept corner, the X-corner dedupe drops the kept ones that are
//!   one corner (the later in raster order of their NMS pixels, and DETECTED less them),
//!   and `MAX_CORNERS` caps what is left. So a core with the fit only and its host give the
//!   same records ([`crate::locator::relocate_cells`]).
//! - **Adapt.** After the frame each cell's threshold moves for the next frame:
//!   fewer than `per_cell` candidates lowers it by a quarter (`t − ⌊t/4⌋`, not below
//!   `⌊THRESHOLD/64⌋`); more than `4·per_cell` raises it by an eighth (`t + max(⌊t/8⌋, 1)`,
//!   not above `4·THRESHOLD`); in between it stays. Every threshold starts at THRESHOLD,
//!   and starts again there when the size, the grid or THRESHOLD change.
//!
//! The state between frames is [`GridState`]: the thresholds of one core (a core of a
//! pool adapts to the frames it gets).

use crate::record::CornerRecord;

/// The largest number of cell columns or rows.
pub const MAX_SIDE: u32 = 16;
/// The largest number of corners kept in a cell.
pub const MAX_PER_CELL: u32 = 8;
/// A cell whose candidates outnumber its slots by more than this raises its threshold.
pub const RAISE_FACTOR: u32 = 4;

/// The grid registers: `cols x rows` cells, `per_cell` corners kept in each.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Grid {
    /// Cell columns, 1..=16.
    pub cols: u32,
    /// Cell rows, 1..=16.
    pub rows: u32,
    /// Corners kept per cell, 1..=8.
    pub per_cell: u32,
}

/// Why a grid cannot run.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum GridError {
    /// The cells are not `CxR`.
    #[error("cells '{0}': expected CxR, e.g. 8x6")]
    Syntax(String),
    /// Columns, rows or corners per cell out of range.
    #[error(
        "grid {cols}x{rows} with {per_cell} per cell: cells must be 1..={MAX_SIDE} a side \
         and per_cell 1..={MAX_PER_CELL}"
    )]
    Range {
        /// Columns asked for.
        cols: u32,
        /// Rows asked for.
        rows: u32,
        /// Corners per cell asked for.
        per_cell: u32,
    },
}

impl Grid {
    /// The grid of `cells` (`CxR`) with `per_cell` corners a cell, checked.
    pub fn parse(cells: &str, per_cell: u32) -> Result<Grid, GridError> {
        let syntax = || GridError::Syntax(cells.to_string());
        let (c, r) = cells.split_once(['x', 'X']).ok_or_else(syntax)?;
        let cols = c.trim().parse().map_err(|_| syntax())?;
        let rows = r.trim().parse().map_err(|_| syntax())?;
        let g = Grid {
            cols,
            rows,
            per_cell,
        };
        g.validate()?;
        Ok(g)
    }

    /// Checks the ranges.
    pub fn validate(&self) -> Result<(), GridError> {
        let side = 1..=MAX_SIDE;
        if side.contains(&self.cols)
            && side.contains(&self.rows)
            && (1..=MAX_PER_CELL).contains(&self.per_cell)
        {
            Ok(())
        } else {
            Err(GridError::Range {
                cols: self.cols,
                rows: self.rows,
                per_cell: self.per_cell,
            })
        }
    }

    /// Number of cells.
    pub fn cells(&self) -> usize {
        (self.cols * self.rows) as usize
    }

    /// The cell size in pixels for a `w x h` frame: `(⌈w/cols⌉, ⌈h/rows⌉)`.
    pub fn cell_size(&self, w: u32, h: u32) -> (u32, u32) {
        (w.div_ceil(self.cols), h.div_ceil(self.rows))
    }

    /// The index (row-major) of the cell that holds pixel `(x, y)` of a `w x h` frame.
    pub fn cell_of(&self, w: u32, h: u32, x: u32, y: u32) -> usize {
        let (cw, ch) = self.cell_size(w, h);
        let (c, r) = ((x / cw).min(self.cols - 1), (y / ch).min(self.rows - 1));
        (r * self.cols + c) as usize
    }
}

/// The GRID register's value for `grid` (hw/SPEC.md §8): COLS in bits 4..0 (0: no grid),
/// ROWS in 12..8, PER_CELL in 19..16.
pub fn register(grid: Option<Grid>) -> u32 {
    grid.map_or(0, |g| {
        (g.cols & 0x1F) | ((g.rows & 0x1F) << 8) | ((g.per_cell & 0xF) << 16)
    })
}

/// The grid a GRID register value asks for (none when COLS is 0), unchecked.
pub fn from_register(value: u32) -> Option<Grid> {
    let cols = value & 0x1F;
    (cols != 0).then_some(Grid {
        cols,
        rows: (value >> 8) & 0x1F,
        per_cell: (value >> 16) & 0xF,
    })
}

impl std::fmt::Display for Grid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}x{}/{}", self.cols, self.rows, self.per_cell)
    }
}

/// The per-cell thresholds of one core, carried from frame to frame.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct GridState {
    /// What the thresholds were adapted for: (grid, width, height, THRESHOLD).
    key: Option<(Grid, u32, u32, u32)>,
    thresholds: Vec<u32>,
}

impl GridState {
    /// The thresholds for a frame of `w x h` with `grid` and THRESHOLD `base`, row-major:
    /// the adapted ones, or all `base` when any of these changed since the last frame.
    pub fn thresholds(&mut self, grid: Grid, w: u32, h: u32, base: u32) -> &[u32] {
        let key = Some((grid, w, h, base));
        if self.key != key {
            self.key = key;
            self.thresholds = vec![base; grid.cells()];
        }
        &self.thresholds
    }

    /// Moves each cell's threshold after a frame in which it had `counts[i]` candidates.
    fn adapt(&mut self, grid: Grid, base: u32, counts: &[u32]) {
        let (floor, ceil) = (base / 64, base.saturating_mul(4));
        let k = grid.per_cell;
        for (t, &n) in self.thresholds.iter_mut().zip(counts) {
            if n < k {
                *t = (*t - *t / 4).max(floor);
            } else if n > RAISE_FACTOR * k {
                *t = t.saturating_add((*t / 8).max(1)).min(ceil);
            }
        }
    }
}

/// The threshold of every pixel of a frame: its cell's (one cell, THRESHOLD, without a grid).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Gate {
    grid: Grid,
    width: u32,
    height: u32,
    thresholds: Vec<u32>,
    min: u32,
}

impl Gate {
    /// One threshold for the whole frame.
    pub fn global(threshold: u32) -> Gate {
        let one = Grid {
            cols: 1,
            rows: 1,
            per_cell: 1,
        };
        Gate::cells(one, 1, 1, &[threshold])
    }

    /// The cells' `thresholds` (row-major, one a cell of `grid`) on a `w x h` frame.
    pub fn cells(grid: Grid, w: u32, h: u32, thresholds: &[u32]) -> Gate {
        assert_eq!(thresholds.len(), grid.cells(), "one threshold a cell");
        Gate {
            grid,
            width: w,
            height: h,
            thresholds: thresholds.to_vec(),
            min: thresholds.iter().copied().min().unwrap_or(0),
        }
    }

    /// The lowest threshold: no candidate anywhere has a score at or below it.
    pub fn min(&self) -> u32 {
        self.min
    }

    /// The threshold at pixel `(x, y)`.
    #[inline]
    pub fn at(&self, x: usize, y: usize) -> u32 {
        if self.thresholds.len() == 1 {
            return self.min;
        }
        let cell = self
            .grid
            .cell_of(self.width, self.height, x as u32, y as u32);
        self.thresholds[cell]
    }
}

/// What the grid kept of one frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Selected {
    /// The records in stream order (band, cell, slot), before the MAX_CORNERS cap.
    pub corners: Vec<CornerRecord>,
    /// Candidates per cell, row-major.
    pub counts: Vec<u32>,
}

/// Keeps the strongest `per_cell` of `candidates` (gated, in raster order of their NMS
/// pixels) in each cell, and adapts `state`'s thresholds for the next frame. `state` must
/// hold this frame's thresholds ([`GridState::thresholds`] with the same arguments).
pub fn select(
    candidates: &[CornerRecord],
    grid: Grid,
    w: u32,
    h: u32,
    base: u32,
    state: &mut GridState,
) -> Selected {
    let k = grid.per_cell as usize;
    let mut slots: Vec<Vec<CornerRecord>> = vec![Vec::with_capacity(k); grid.cells()];
    let mut counts = vec![0u32; grid.cells()];
    for c in candidates {
        let cell = grid.cell_of(w, h, c.x as u32, c.y as u32);
        counts[cell] = counts[cell].saturating_add(1);
        let kept = &mut slots[cell];
        if kept.len() < k {
            kept.push(*c);
            continue;
        }
        // The lowest kept score, the first slot among equals.
        let (low, _) = kept
            .iter()
            .enumerate()
            .fold((0, u32::MAX), |(i, s), (j, r)| {
                if r.score < s {
                    (j, r.score)
                } else {
                    (i, s)
                }
            });
        if c.score > kept[low].score {
            kept[low] = *c;
        }
    }
    state.adapt(grid, base, &counts);
    Selected {
        corners: slots.into_iter().flatten().collect(),
        counts,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(x: u16, y: u16, score: u32) -> CornerRecord {
        CornerRecord {
            x,
            y,
            dx: 0,
            dy: 0,
            score,
        }
    }

    #[test]
    fn parse_and_limits() {
        let g = Grid::parse("8x6", 4).unwrap();
        assert_eq!((g.cols, g.rows, g.per_cell, g.cells()), (8, 6, 4, 48));
        assert_eq!(g.to_string(), "8x6/4");
        assert!(Grid::parse("16X16", 8).is_ok());
        for (cells, k) in [("8", 4), ("8x", 4), ("axb", 4), ("0x6", 4), ("17x1", 4)] {
            assert!(Grid::parse(cells, k).is_err(), "{cells}");
        }
        assert!(Grid::parse("8x6", 0).is_err());
        assert!(Grid::parse("8x6", 9).is_err());
        assert!(Grid::parse("8x6", 9)
            .unwrap_err()
            .to_string()
            .contains("per_cell 1..=8"));
    }

    #[test]
    fn cells_cover_the_frame() {
        // 1241 = 8 cells of 156 (the last 149 wide); 376 = 6 rows of 63 (the last 61).
        let g = Grid::parse("8x6", 4).unwrap();
        assert_eq!(g.cell_size(1241, 376), (156, 63));
        assert_eq!(g.cell_of(1241, 376, 0, 0), 0);
        assert_eq!(g.cell_of(1241, 376, 155, 62), 0);
        assert_eq!(g.cell_of(1241, 376, 156, 62), 1);
        assert_eq!(g.cell_of(1241, 376, 1240, 375), 47);
        assert_eq!(g.cell_of(1241, 376, 156, 63), 9);
    }

    #[test]
    fn keeps_the_strongest_in_slot_order_and_emits_by_band() {
        let g = Grid::parse("2x2", 2).unwrap();
        let (w, h) = (64, 64);
        let mut st = GridState::default();
        st.thresholds(g, w, h, 100);
        let c = [
            rec(40, 2, 500), // cell 1
            rec(1, 3, 300),  // cell 0, slot 0
            rec(2, 3, 200),  // cell 0, slot 1
            rec(3, 3, 200),  // equal to the lowest: not kept
            rec(4, 3, 400),  // replaces slot 1 (200)
            rec(5, 3, 350),  // replaces slot 0 (300)
            rec(9, 40, 700), // cell 2
        ];
        let s = select(&c, g, w, h, 100, &mut st);
        assert_eq!(s.counts, vec![5, 1, 1, 0]);
        let got: Vec<_> = s.corners.iter().map(|r| (r.x, r.y, r.score)).collect();
        assert_eq!(
            got,
            vec![(5, 3, 350), (4, 3, 400), (40, 2, 500), (9, 40, 700)]
        );
    }

    #[test]
    fn thresholds_adapt_within_their_bounds() {
        let g = Grid::parse("2x1", 1).unwrap();
        let mut st = GridState::default();
        assert_eq!(st.thresholds(g, 64, 64, 1000), &[1000, 1000]);
        // Cell 0 empty: 1000 → 750 → 563 ...; cell 1 with 5 > 4·1 candidates: +1/8.
        let many: Vec<_> = (0..5).map(|i| rec(40 + i, 10, 2000)).collect();
        select(&many, g, 64, 64, 1000, &mut st);
        assert_eq!(st.thresholds(g, 64, 64, 1000), &[750, 1125]);
        for _ in 0..40 {
            select(&many, g, 64, 64, 1000, &mut st);
        }
        assert_eq!(st.thresholds(g, 64, 64, 1000), &[15, 4000]); // floor 1000/64, cap 4·1000
                                                                 // Four candidates (in the hysteresis band) leave cell 1 alone.
        select(&many[..4], g, 64, 64, 1000, &mut st);
        assert_eq!(st.thresholds(g, 64, 64, 1000)[1], 4000);
        // A new THRESHOLD starts again.
        assert_eq!(st.thresholds(g, 64, 64, 999), &[999, 999]);
        // A zero threshold stays a legal one: the raise is at least 1, the cap is 0.
        let mut z = GridState::default();
        z.thresholds(g, 64, 64, 0);
        select(&many, g, 64, 64, 0, &mut z);
        assert_eq!(z.thresholds(g, 64, 64, 0), &[0, 0]);
    }
}
