//! # harrier-runtime
//!
//! The runtime around the harrier Harris cores: backends, the five-core scheduler, frame
//! sources, the consumer API, the feature service and its wire protocol.
//!
//! ```
//! use harrier_runtime::{backend, frame::Frame};
//! use harrier_sim::Config;
//!
//! let mut pixels = vec![0u8; 64 * 64];
//! for y in 16..48 {
//!     for x in 16..48 {
//!         pixels[y * 64 + x] = 255;
//!     }
//! }
//! let frame = Frame::new(64, 64, pixels).unwrap();
//! let det = backend::detect(backend::BackendKind::Sim, &frame, &Config::new(64, 64), 0);
//! assert_eq!(det.corners.len(), 4);
//! assert!((det.corners[0].x - 16.0).abs() < 1.0);
//! ```

pub mod backend;
pub mod bench;
pub mod client;
pub mod config;
pub mod detection;
pub mod frame;
pub mod output;
pub mod overlay;
pub mod pipeline;
pub mod protocol;
pub mod queue;
pub mod result;
pub mod scheduler;
pub mod service;
pub mod source;
pub mod track;
#[cfg(feature = "v4l2")]
pub mod v4l2;
pub mod vo;
