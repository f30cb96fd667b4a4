//! # harrier-sim
//!
//! The bit-exact software twin of the harrier Harris-corner core (the contract is
//! `hw/SPEC.md`), and the float reference beside it.
//!
//! ```
//! use harrier_sim::{model, Config};
//!
//! // A bright square on a dark field has four corners.
//! let (w, h) = (64u32, 64u32);
//! let mut pixels = vec![10u8; (w * h) as usize];
//! for y in 20..44 {
//!     for x in 20..44 {
//!         pixels[y * w as usize + x] = 200;
//!     }
//! }
//! let out = model::run_frame(&pixels, &Config::new(w, h), 0);
//! assert_eq!(out.corners.len(), 4);
//! assert_eq!(out.end.corners, 4);
//! let bytes = out.bytes(); // what the core writes to memory, 16 bytes a record
//! assert_eq!(bytes.len(), 5 * 16);
//! ```

pub mod agreement;
pub mod config;
pub mod fast;
pub mod grid;
pub mod kernel;
pub mod locator;
pub mod model;
pub mod opencv_style;
pub mod polygons;
pub mod record;
pub mod reference;
pub mod regs;
pub mod spec;

pub use config::{Config, ConfigError};
pub use grid::{Grid, GridState};
pub use locator::Locator;
pub use record::{decode_frame, CornerRecord, DecodeError, EndOfFrame, FrameRecords};
