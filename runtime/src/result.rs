//! What the runtime hands a consumer for every frame: corners, or an explicit drop or error.

use std::time::Duration;

use crate::capture::{Capture, Clock};

use crate::detection::{Corner, Detection};

/// Why a frame has no corners although it was submitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DropReason {
    /// The input queue was full (the cores could not keep up) and the policy is drop-oldest.
    QueueFull,
    /// The consumer did not keep up and the policy is drop-oldest.
    SlowConsumer,
    /// The runtime was shutting down.
    Shutdown,
}

impl DropReason {
    /// A short name.
    pub fn name(self) -> &'static str {
        match self {
            DropReason::QueueFull => "queue-full",
            DropReason::SlowConsumer => "slow-consumer",
            DropReason::Shutdown => "shutdown",
        }
    }
}

/// What became of a frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// The core answered.
    Corners(Detection),
    /// The frame was dropped, on purpose.
    Dropped(DropReason),
    /// The frame could not be processed (unreadable file, every core failed it, ...).
    Error(String),
}

/// Where the time went, per frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Timings {
    /// From submission to a core taking it.
    pub queued: Duration,
    /// On the core (including loading the frame, for files).
    pub on_core: Duration,
    /// From submission to the result being ready for the consumer.
    pub total: Duration,
}

/// The result of one frame, as the consumer API, the service and `harrier run` see it.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameResult {
    /// Camera (stream) id.
    pub camera: u32,
    /// The frame's sequence number within its camera.
    pub seq: u64,
    /// Where it came from (a file name, `camera0`, ...).
    pub source: String,
    /// When it was captured, and on which clock.
    pub capture: Capture,
    /// Frame width (0 if it could not be read).
    pub width: u32,
    /// Frame height.
    pub height: u32,
    /// The score threshold the frame ran with (it changes with the adaptive threshold).
    pub threshold: u32,
    /// Corners, or why not.
    pub outcome: Outcome,
    /// Time spent.
    pub timings: Timings,
    /// The core that ran it.
    pub core: Option<usize>,
    /// The frame's pixels, when the scheduler was asked to keep them
    /// ([`SchedulerConfig::keep_frames`](crate::scheduler::SchedulerConfig::keep_frames)):
    /// the buffer the core read, moved here, not copied (a KLT tracker needs the pixels).
    pub frame: Option<std::sync::Arc<crate::frame::Frame>>,
}

impl FrameResult {
    /// The corners (empty for a dropped or failed frame).
    pub fn corners(&self) -> &[Corner] {
        match &self.outcome {
            Outcome::Corners(d) => &d.corners,
            _ => &[],
        }
    }
    /// The detection, if the frame has one.
    pub fn detection(&self) -> Option<&Detection> {
        match &self.outcome {
            Outcome::Corners(d) => Some(d),
            _ => None,
        }
    }
    /// The hardware list was cut at MAX_CORNERS.
    pub fn overflow(&self) -> bool {
        self.detection().is_some_and(|d| d.overflow)
    }
    /// Capture time in nanoseconds on [`FrameResult::clock`].
    pub fn capture_ns(&self) -> u64 {
        self.capture.ns
    }
    /// The clock of the capture time.
    pub fn clock(&self) -> Clock {
        self.capture.clock
    }
    /// The line `harrier run` writes: the fields of `harrier detect --format json`, plus
    /// `source`, `seq` and `camera`; a dropped frame has `dropped`, a failed one `error`.
    pub fn to_json_line(&self) -> String {
        #[derive(serde::Serialize)]
        struct Line<'a> {
            #[serde(flatten)]
            det: Option<&'a Detection>,
            #[serde(skip_serializing_if = "Option::is_none")]
            dropped: Option<&'static str>,
            #[serde(skip_serializing_if = "Option::is_none")]
            error: Option<&'a str>,
            source: &'a str,
            seq: u64,
            camera: u32,
            capture_ns: u64,
            clock: Clock,
        }
        let line = Line {
            det: self.detection(),
            dropped: match &self.outcome {
                Outcome::Dropped(r) => Some(r.name()),
                _ => None,
            },
            error: match &self.outcome {
                Outcome::Error(e) => Some(e),
                _ => None,
            },
            source: &self.source,
            seq: self.seq,
            camera: self.camera,
            capture_ns: self.capture.ns,
            clock: self.capture.clock,
        };
        serde_json::to_string(&line).expect("serialisable")
    }
}
