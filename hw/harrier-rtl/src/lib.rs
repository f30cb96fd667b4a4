//! # harrier-rtl
//!
//! The Verilated RTL of the harrier Harris core (`hw/rtl/harris_core.v`) behind the same
//! interface as the bit-exact model `harrier-sim`: AXI-Lite register writes and reads,
//! an AXI4-Stream of 8-bit pixels in, the 16-byte records out, with configurable input
//! gaps (tvalid low) and output backpressure (tready low). Records are decoded with
//! `harrier_sim::record::decode_frame`, the one decoder.
//!
//! Build with `--features rtl` (needs Verilator 5 and a C++ compiler); without it every
//! constructor returns [`RtlError::NotBuilt`].
//!
//! ```no_run
//! use harrier_sim::Config;
//! let (w, h) = (64u32, 64u32);
//! let mut pixels = vec![10u8; (w * h) as usize];
//! for y in 20..44 {
//!     for x in 20..44 {
//!         pixels[y * w as usize + x] = 200;
//!     }
//! }
//! let cfg = Config::new(w, h);
//! let rtl = harrier_rtl::run_frame(&pixels, &cfg, 0).unwrap();
//! let model = harrier_sim::model::run_stream(&pixels, &cfg, 0);
//! assert!(harrier_rtl::same_except_cycles(&rtl.bytes(), &model.bytes()));
//! assert_eq!(rtl.corners.len(), 4);
//! ```

mod ffi;

use std::cell::RefCell;

use ffi::{HcIn, HcOut, HcTaps, Model};
use harrier_sim::model::FrameOutput;
use harrier_sim::record::{decode_frame, DecodeError};
use harrier_sim::regs;
use harrier_sim::Config;

/// Register offsets: `harrier_sim::regs::offset`, the one register map.
pub use harrier_sim::regs::offset as offsets;

/// Which non-maximum suppression the Verilated core was built with (`NMS_LOG`, and
/// CAPS.NMS_LOG as the core reports it). Both are linked; the results are the same bytes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Nms {
    /// `NMS_LOG = 1`, the default build: the paper's logarithmic NMS.
    #[default]
    Logarithmic,
    /// `NMS_LOG = 0`: the factored NMS (row maxima by a chain of comparators).
    Factored,
}

/// What can go wrong driving the Verilated core.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RtlError {
    /// The crate was built without the `rtl` feature (no Verilated model linked).
    #[error("harrier-rtl was built without the `rtl` feature: rebuild with `--features rtl` (needs verilator)")]
    NotBuilt,
    /// An empty stream: the DMA sends at least one beat.
    #[error("an input stream needs at least one beat")]
    EmptyStream,
    /// The core stopped making progress.
    #[error("no end-of-frame record after {cycles} cycles ({consumed} of {len} beats accepted)")]
    Timeout {
        /// Cycles simulated.
        cycles: u64,
        /// Input beats the core accepted.
        consumed: usize,
        /// Input beats offered.
        len: usize,
    },
    /// The output bytes are not a well-formed frame.
    #[error("malformed output: {0}")]
    Decode(#[from] DecodeError),
    /// A register access got an error response.
    #[error("AXI-Lite {op} at {offset:#x}: response {resp}")]
    Bus {
        /// "read" or "write".
        op: &'static str,
        /// Register offset.
        offset: u32,
        /// The response code.
        resp: u32,
    },
}

/// Input gaps and output backpressure, as probabilities in percent per cycle, from a
/// seeded generator (so a failing case replays exactly).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stall {
    /// Chance (0..=100) that s_axis_tvalid is low in a cycle when a beat is waiting.
    pub in_gap_pct: u32,
    /// Chance (0..=100) that m_axis_tready is low in a cycle.
    pub out_stall_pct: u32,
    /// Seed of the generator.
    pub seed: u64,
}

impl Stall {
    /// Input always valid, output always ready.
    pub const NONE: Stall = Stall {
        in_gap_pct: 0,
        out_stall_pct: 0,
        seed: 1,
    };

    /// Random gaps and backpressure.
    pub fn random(in_gap_pct: u32, out_stall_pct: u32, seed: u64) -> Stall {
        Stall {
            in_gap_pct,
            out_stall_pct,
            seed,
        }
    }
}

/// xorshift64*: small, seeded, good enough for stall patterns.
#[derive(Debug, Clone)]
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    fn pct(&mut self, p: u32) -> bool {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let r = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 32;
        (r % 100) < p as u64
    }
}

/// One stream's output as the bus saw it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StreamRun {
    /// The output bytes, beat 0 of each record first (little-endian).
    pub bytes: Vec<u8>,
    /// Cycles from the first input beat accepted to the end-of-frame record's last beat
    /// accepted, inclusive, as measured on the pins.
    pub measured_cycles: u64,
    /// Cycles simulated for this call.
    pub sim_cycles: u64,
}

/// The intermediate stages of a frame as the RTL computed them, sampled at the stage
/// outputs (`ix`, `iy` after the derivatives, `sxx`, `syy`, `sxy` after the smoothing,
/// `score` after the score stage), row-major `width * height`; compare them with
/// `harrier_sim::model::stages` inside each stage's region (SPEC.md §2).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Taps {
    /// Frame width.
    pub width: usize,
    /// Frame height.
    pub height: usize,
    /// x moment.
    pub ix: Vec<i32>,
    /// y moment.
    pub iy: Vec<i32>,
    /// Smoothed Gx².
    pub sxx: Vec<i32>,
    /// Smoothed Gy².
    pub syy: Vec<i32>,
    /// Smoothed Gx·Gy.
    pub sxy: Vec<i32>,
    /// Harris score (zero outside the scored region, as the RTL masks it).
    pub score: Vec<i32>,
}

impl Taps {
    fn new(width: usize, height: usize) -> Taps {
        let z = vec![0; width * height];
        Taps {
            width,
            height,
            ix: z.clone(),
            iy: z.clone(),
            sxx: z.clone(),
            syy: z.clone(),
            sxy: z.clone(),
            score: z,
        }
    }

    /// The frame position of the window centre `offset` slots before a tag's slot.
    fn centre(&self, tag: u64, offset: usize) -> Option<usize> {
        let live = (tag >> 33) & 1 == 1;
        let (x, y) = ((tag & 0xFFFF) as usize, ((tag >> 16) & 0xFFFF) as usize);
        (live && x >= offset && y >= offset && y - offset < self.height && x < self.width)
            .then(|| (y - offset) * self.width + x - offset)
    }

    fn record(&mut self, t: &HcTaps) {
        if let Some(i) = self.centre(t.tag_i, 3) {
            self.ix[i] = t.ix;
            self.iy[i] = t.iy;
        }
        if let Some(i) = self.centre(t.tag_s, 5) {
            self.sxx[i] = t.sxx;
            self.syy[i] = t.syy;
            self.sxy[i] = t.sxy;
        }
        if let Some(i) = self.centre(t.tag_r, 5) {
            self.score[i] = t.score;
        }
    }
}

/// One Verilated Harris core with its clock. Not `Send`: the model is single-threaded.
#[derive(Debug)]
pub struct RtlCore {
    model: Model,
    out: HcOut,
    inp: HcIn,
    cycle: u64,
    taps: Option<Taps>,
}

impl RtlCore {
    /// A core of the default build (logarithmic NMS) after a synchronous reset.
    pub fn new() -> Result<RtlCore, RtlError> {
        Self::with_nms(Nms::default())
    }

    /// A core of the build with this NMS, after a synchronous reset.
    pub fn with_nms(nms: Nms) -> Result<RtlCore, RtlError> {
        let model = Model::new(nms).ok_or(RtlError::NotBuilt)?;
        let mut core = RtlCore {
            model,
            out: HcOut::default(),
            inp: HcIn::default(),
            cycle: 0,
            taps: None,
        };
        core.inp.rst = 1;
        for _ in 0..4 {
            core.tick();
        }
        core.inp.rst = 0;
        core.tick();
        Ok(core)
    }

    /// Clock cycles since construction.
    pub fn cycle(&self) -> u64 {
        self.cycle
    }

    /// The interrupt line.
    pub fn irq(&self) -> bool {
        self.out.irq != 0
    }

    fn tick(&mut self) {
        match &mut self.taps {
            None => self.out = self.model.step(&self.inp),
            Some(taps) => {
                let mut raw = HcTaps::default();
                self.out = self.model.step_taps(&self.inp, &mut raw);
                if raw.ce != 0 {
                    taps.record(&raw);
                }
            }
        }
        self.cycle += 1;
    }

    /// Starts sampling the stage outputs for frames of this size (slower).
    pub fn capture_taps(&mut self, width: u32, height: u32) {
        self.taps = Some(Taps::new(width as usize, height as usize));
    }

    /// Stops sampling and returns what was sampled.
    pub fn take_taps(&mut self) -> Option<Taps> {
        self.taps.take()
    }

    /// An AXI-Lite write of all four bytes.
    pub fn write_reg(&mut self, offset: u32, value: u32) -> Result<(), RtlError> {
        self.write_reg_strb(offset, value, 0xF)
    }

    /// An AXI-Lite write with byte strobes.
    pub fn write_reg_strb(&mut self, offset: u32, value: u32, strb: u32) -> Result<(), RtlError> {
        self.inp.awaddr = offset & 0xFFF;
        self.inp.wdata = value;
        self.inp.wstrb = strb & 0xF;
        self.inp.awvalid = 1;
        self.inp.wvalid = 1;
        self.inp.bready = 1;
        let (mut aw_done, mut w_done) = (false, false);
        for _ in 0..100 {
            let before = self.out;
            self.tick();
            if self.inp.awvalid != 0 && before.awready != 0 {
                aw_done = true;
                self.inp.awvalid = 0;
            }
            if self.inp.wvalid != 0 && before.wready != 0 {
                w_done = true;
                self.inp.wvalid = 0;
            }
            if aw_done && w_done && before.bvalid != 0 {
                self.inp.bready = 0;
                return match before.bresp {
                    0 => Ok(()),
                    resp => Err(RtlError::Bus {
                        op: "write",
                        offset,
                        resp,
                    }),
                };
            }
        }
        Err(RtlError::Bus {
            op: "write",
            offset,
            resp: u32::MAX,
        })
    }

    /// An AXI-Lite read.
    pub fn read_reg(&mut self, offset: u32) -> Result<u32, RtlError> {
        self.inp.araddr = offset & 0xFFF;
        self.inp.arvalid = 1;
        self.inp.rready = 1;
        for _ in 0..100 {
            let before = self.out;
            self.tick();
            if self.inp.arvalid != 0 && before.arready != 0 {
                self.inp.arvalid = 0;
            }
            if before.rvalid != 0 {
                self.inp.rready = 0;
                return match before.rresp {
                    0 => Ok(before.rdata),
                    resp => Err(RtlError::Bus {
                        op: "read",
                        offset,
                        resp,
                    }),
                };
            }
        }
        Err(RtlError::Bus {
            op: "read",
            offset,
            resp: u32::MAX,
        })
    }

    /// Writes the frame registers and sets CONTROL.ENABLE (keeping IRQ_EN as it was).
    pub fn configure(&mut self, cfg: &Config) -> Result<(), RtlError> {
        self.write_reg(offsets::WIDTH, cfg.width)?;
        self.write_reg(offsets::HEIGHT, cfg.height)?;
        self.write_reg(offsets::THRESHOLD, cfg.threshold)?;
        self.write_reg(offsets::K, cfg.k)?;
        self.write_reg(offsets::MAX_CORNERS, cfg.max_corners)?;
        self.write_reg(offsets::GRID, harrier_sim::grid::register(cfg.grid))?;
        let irq_en = self.read_reg(offsets::CONTROL)? & regs::bits::CONTROL_IRQ_EN;
        self.write_reg(offsets::CONTROL, regs::bits::CONTROL_ENABLE | irq_en)
    }

    /// Streams several transfers back to back (each closed by TLAST) and collects the
    /// output up to as many end-of-frame records. The core must be configured; the
    /// registers stay as they are for all of them.
    pub fn run_streams(
        &mut self,
        streams: &[&[u8]],
        stall: &Stall,
    ) -> Result<Vec<StreamRun>, RtlError> {
        self.run_streams_with_write(streams, stall, None)
    }

    /// As [`RtlCore::run_streams`], with one AXI-Lite write `(cycle, offset, value)`
    /// started `cycle` cycles into the run while both streams go on (e.g. a SOFT_RESET in
    /// the middle of a frame, the input transfer still being sent up to its TLAST).
    pub fn run_streams_with_write(
        &mut self,
        streams: &[&[u8]],
        stall: &Stall,
        write: Option<(u64, u32, u32)>,
    ) -> Result<Vec<StreamRun>, RtlError> {
        if streams.iter().any(|s| s.is_empty()) {
            return Err(RtlError::EmptyStream);
        }
        let total: usize = streams.iter().map(|s| s.len()).sum();
        let max_w = regs::MAX_SIZE_VALUE as u64 & 0xFFFF;
        let budget = 20 * total as u64 + 64 * (max_w + 1000) * streams.len() as u64 + 100_000;
        let mut rng = Rng::new(stall.seed);
        let (mut si, mut bi) = (0usize, 0usize); // stream, beat
        let mut runs = Vec::with_capacity(streams.len());
        let mut bytes = Vec::new();
        let mut first_in: Vec<Option<u64>> = vec![None; streams.len()];
        let mut consumed = 0usize;
        let start = self.cycle;
        self.inp.s_tvalid = 0;
        while runs.len() < streams.len() {
            if self.cycle - start > budget {
                return Err(RtlError::Timeout {
                    cycles: self.cycle - start,
                    consumed,
                    len: total,
                });
            }
            // drive
            if si < streams.len() {
                if self.inp.s_tvalid == 0 {
                    self.inp.s_tvalid = u32::from(!rng.pct(stall.in_gap_pct));
                }
                self.inp.s_tdata = streams[si][bi] as u32;
                self.inp.s_tlast = u32::from(bi + 1 == streams[si].len());
            } else {
                self.inp.s_tvalid = 0;
            }
            self.inp.m_tready = u32::from(!rng.pct(stall.out_stall_pct));
            if let Some((at, offset, value)) = write {
                if self.cycle - start == at {
                    self.inp.awaddr = offset & 0xFFF;
                    self.inp.wdata = value;
                    self.inp.wstrb = 0xF;
                    self.inp.awvalid = 1;
                    self.inp.wvalid = 1;
                    self.inp.bready = 1;
                }
            }
            let before = self.out;
            let now = self.cycle;
            self.tick();
            if self.inp.awvalid != 0 && before.awready != 0 {
                self.inp.awvalid = 0;
            }
            if self.inp.wvalid != 0 && before.wready != 0 {
                self.inp.wvalid = 0;
            }
            if self.inp.bready != 0 && before.bvalid != 0 {
                self.inp.bready = 0;
                if before.bresp != 0 {
                    return Err(RtlError::Bus {
                        op: "write",
                        offset: write.map_or(0, |w| w.1),
                        resp: before.bresp,
                    });
                }
            }
            // handshakes of the cycle just simulated
            if self.inp.s_tvalid != 0 && before.s_tready != 0 {
                if bi == 0 {
                    first_in[si] = Some(now);
                }
                consumed += 1;
                bi += 1;
                self.inp.s_tvalid = 0;
                if bi == streams[si].len() {
                    si += 1;
                    bi = 0;
                }
            }
            if before.m_tvalid != 0 && self.inp.m_tready != 0 {
                bytes.extend_from_slice(&before.m_tdata.to_le_bytes());
                if before.m_tlast != 0 {
                    let idx = runs.len();
                    let measured = first_in[idx].map_or(0, |f| now - f + 1);
                    runs.push(StreamRun {
                        bytes: std::mem::take(&mut bytes),
                        measured_cycles: measured,
                        sim_cycles: self.cycle - start,
                    });
                }
            }
        }
        self.inp.s_tvalid = 0;
        self.inp.m_tready = 0;
        Ok(runs)
    }

    /// Takes the output up to and including its next TLAST beat, with no input offered.
    pub fn read_output(&mut self) -> Result<Vec<u8>, RtlError> {
        let mut bytes = Vec::new();
        self.inp.s_tvalid = 0;
        self.inp.m_tready = 1;
        for _ in 0..100_000 {
            let before = self.out;
            self.tick();
            if before.m_tvalid != 0 {
                bytes.extend_from_slice(&before.m_tdata.to_le_bytes());
                if before.m_tlast != 0 {
                    self.inp.m_tready = 0;
                    return Ok(bytes);
                }
            }
        }
        Err(RtlError::Timeout {
            cycles: 100_000,
            consumed: 0,
            len: 0,
        })
    }

    /// Offers `beats` on the input stream (TLAST on the last one if `tlast`) with no
    /// gaps, discarding any output, and returns once the core has accepted them all:
    /// for tests that cut a frame short with SOFT_RESET.
    pub fn feed_beats(&mut self, beats: &[u8], tlast: bool) -> Result<(), RtlError> {
        let budget = 20 * beats.len() as u64 + 10_000;
        let start = self.cycle;
        let mut i = 0;
        self.inp.m_tready = 1;
        while i < beats.len() {
            if self.cycle - start > budget {
                return Err(RtlError::Timeout {
                    cycles: self.cycle - start,
                    consumed: i,
                    len: beats.len(),
                });
            }
            self.inp.s_tvalid = 1;
            self.inp.s_tdata = beats[i] as u32;
            self.inp.s_tlast = u32::from(tlast && i + 1 == beats.len());
            let before = self.out;
            self.tick();
            if before.s_tready != 0 {
                i += 1;
            }
        }
        self.inp.s_tvalid = 0;
        self.inp.m_tready = 0;
        Ok(())
    }

    /// Streams one transfer (TLAST on its last beat, no gaps, the output always taken) for
    /// exactly `cycles` cycles, then holds the reset input high for `reset` cycles, wherever
    /// the frame is: for tests that reset the core in a chosen cycle (a run with
    /// [`Stall::NONE`] from the same state passes through the same cycles). The registers
    /// are at their reset values after it.
    pub fn stream_then_reset(&mut self, stream: &[u8], cycles: u64, reset: u32) {
        let mut i = 0;
        self.inp.m_tready = 1;
        for _ in 0..cycles {
            self.inp.s_tvalid = u32::from(i < stream.len());
            self.inp.s_tdata = stream.get(i).map_or(0, |&b| b as u32);
            self.inp.s_tlast = u32::from(i + 1 == stream.len());
            let before = self.out;
            self.tick();
            if self.inp.s_tvalid != 0 && before.s_tready != 0 {
                i += 1;
            }
        }
        self.inp = HcIn {
            rst: 1,
            ..HcIn::default()
        };
        for _ in 0..reset {
            self.tick();
        }
        self.inp.rst = 0;
        self.tick();
    }

    /// Streams one transfer (TLAST on its last beat) and returns the output bytes up to
    /// and including the end-of-frame record. The core must be configured.
    pub fn run_stream(&mut self, stream: &[u8], stall: &Stall) -> Result<StreamRun, RtlError> {
        Ok(self.run_streams(&[stream], stall)?.remove(0))
    }

    /// Configures the core for `cfg`, runs `stream` and decodes the result into the
    /// model's [`FrameOutput`] (DETECTED read back from its register).
    pub fn run_frame(
        &mut self,
        stream: &[u8],
        cfg: &Config,
        stall: &Stall,
    ) -> Result<FrameOutput, RtlError> {
        self.configure(cfg)?;
        let run = self.run_stream(stream, stall)?;
        let rec = decode_frame(&run.bytes)?;
        let detected = self.read_reg(offsets::DETECTED)?;
        Ok(FrameOutput {
            corners: rec.corners,
            end: rec.end,
            detected,
        })
    }
}

/// Byte offset of the cycles field in an end-of-frame record (SPEC.md §6).
pub const CYCLES_FIELD: std::ops::Range<usize> = 8..12;

/// True if two output byte streams are equal except for the cycles field of their
/// end-of-frame records (the one field a bit-exact comparison leaves out).
pub fn same_except_cycles(a: &[u8], b: &[u8]) -> bool {
    use harrier_sim::record::{KIND_END, RECORD_BYTES};
    a.len() == b.len()
        && a.chunks(RECORD_BYTES)
            .zip(b.chunks(RECORD_BYTES))
            .all(|(x, y)| {
                if x.len() == RECORD_BYTES && x[15] == KIND_END && y[15] == KIND_END {
                    x[..CYCLES_FIELD.start] == y[..CYCLES_FIELD.start]
                        && x[CYCLES_FIELD.end..] == y[CYCLES_FIELD.end..]
                } else {
                    x == y
                }
            })
}

thread_local! {
    static CORE: RefCell<Option<RtlCore>> = const { RefCell::new(None) };
}

/// The runtime's entry point, with the signature of `harrier_sim::model::run_stream`:
/// runs `stream` through this thread's Verilated core with the registers of `cfg`, no
/// stalls, and returns what the core sent. `frame` is the FRAMES counter the frame
/// must carry: the core is brought to it first (CLEAR_COUNTERS, then empty frames,
/// when it differs), so a caller that numbers frames 0, 1, 2, ... costs nothing extra.
pub fn run_frame(stream: &[u8], cfg: &Config, frame: u32) -> Result<FrameOutput, RtlError> {
    CORE.with(|cell| {
        let mut slot = cell.borrow_mut();
        if slot.is_none() {
            *slot = Some(RtlCore::new()?);
        }
        let core = slot.as_mut().expect("just set");
        sync_frames(core, frame)?;
        core.run_frame(stream, cfg, &Stall::NONE)
    })
}

/// Brings the FRAMES counter to `frame` (CLEAR_COUNTERS, then one-beat BAD_CONFIG
/// frames; SIZE_ERRORS is cleared too and not advanced by them).
pub fn sync_frames(core: &mut RtlCore, frame: u32) -> Result<(), RtlError> {
    let mut now = core.read_reg(offsets::FRAMES)?;
    if now == frame {
        return Ok(());
    }
    if now > frame {
        core.write_reg(offsets::CONTROL, regs::bits::CONTROL_CLEAR_COUNTERS)?; // ENABLE drops
        now = 0;
    }
    if now < frame {
        let (w, h) = (
            core.read_reg(offsets::WIDTH)?,
            core.read_reg(offsets::HEIGHT)?,
        );
        core.write_reg(offsets::WIDTH, 0)?;
        core.write_reg(offsets::CONTROL, regs::bits::CONTROL_ENABLE)?;
        for _ in now..frame {
            core.run_stream(&[0], &Stall::NONE)?;
        }
        core.write_reg(offsets::WIDTH, w)?;
        core.write_reg(offsets::HEIGHT, h)?;
    }
    Ok(())
}
