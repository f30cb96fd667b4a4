//! # harrier-runtime
//!
//! The runtime around the harrier Harris cores: backends behind one trait (`sim`, `cpu`,
//! `fpga`, `null`), the five-core [scheduler], frame [sources](source), the consumer API a
//! visual-odometry front end reads (an async `Stream` of per-frame results, with
//! [VO selection](vo)), the feature [service] and its wire [protocol]. The `harrier` CLI (crate `harrier`, in
//! cli/) and the benchmark harness (`harrier-bench`, in bench/) are built on it.
//!
//! In process, a VO consumer reads corners like this:
//!
//! ```
//! use futures::StreamExt;
//! use harrier_runtime::backend::SoftwareBackend;
//! use harrier_runtime::pipeline::{self, Feed, Plan};
//! use harrier_runtime::scheduler::SchedulerConfig;
//! use harrier_runtime::{source, vo};
//!
//! let mut cfg = SchedulerConfig::with_cores(5);
//! cfg.selection.bucket = Some(vo::Bucket { width: 50, height: 50, per_bucket: 2 });
//! let backend = SoftwareBackend::sim();
//! let plan = Plan::new(&backend, cfg).feed(Feed {
//!     camera: 0,
//!     source: source::open("synthetic:squares:320x240:4", None).unwrap(),
//!     limit: None,
//!     fps: None,
//! });
//! let (results, finish) = pipeline::start(plan).unwrap().split();
//! let rt = tokio::runtime::Builder::new_current_thread().build().unwrap();
//! rt.block_on(async {
//!     let mut stream = results.into_stream();
//!     let mut seq = 0;
//!     while let Some(r) = stream.next().await {
//!         assert_eq!((r.camera, r.seq), (0, seq));
//!         assert!(!r.corners().is_empty()); // x, y (OpenCV convention), score
//!         seq += 1;
//!     }
//!     assert_eq!(seq, 4);
//! });
//! assert_eq!(finish.join().completed, 4);
//! ```
//!
//! One frame, without a scheduler:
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
//! let det = backend::detect(backend::BackendKind::Sim, &frame, &Config::new(64, 64), 0).unwrap();
//! assert_eq!(det.corners.len(), 4);
//! assert!((det.corners[0].x - 16.0).abs() < 1.0);
//! ```

pub mod backend;
pub mod capture;
pub mod client;
pub mod config;
pub mod corridor;
pub mod detection;
pub mod dma_frame;
pub mod epipolar;
pub mod frame;
pub mod frontend;
pub mod klt;
pub mod output;
pub mod overlay;
pub mod pipeline;
pub mod protocol;
pub mod queue;
pub mod result;
pub mod ring;
pub mod scheduler;
pub mod service;
pub mod source;
pub mod track;
#[cfg(feature = "v4l2")]
pub mod v4l2;
pub mod vo;
