//! The Harris core's AXI-Lite registers, as `harrier_sim::regs` defines them (the single
//! source of truth): identity check, configuration, status and counters.

use harrier_sim::regs::{self, bits, offset};
use harrier_sim::Config;

use crate::error::{DriverError, Result};
use crate::hal::RegisterWindow;

/// The register-map major version this driver implements.
pub const KNOWN_MAJOR: u32 = regs::VERSION_VALUE >> 16;

const HIGHEST: usize = offset::SIZE_ERRORS as usize + 4;
const _: () = assert!(HIGHEST <= regs::WINDOW_BYTES as usize);

/// What a core says it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Identity {
    /// ID register (`0x48415252`, "HARR").
    pub id: u32,
    /// VERSION register (major.minor.patch in 16.8.8 bits).
    pub version: u32,
    /// CAPS register.
    pub caps: u32,
    /// MAX_SIZE register: (max width, max height).
    pub max_size: (u32, u32),
}

impl Identity {
    /// CAPS.GRID: the build has the per-cell grid (`harris_core #(.GRID(1))`).
    pub fn has_grid(&self) -> bool {
        self.caps & harrier_sim::regs::CAPS_GRID != 0
    }
}

/// The core's counters after a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// FRAMES: end-of-frame records since reset or CLEAR_COUNTERS.
    pub frames: u32,
    /// CORNERS: corner records of the last frame.
    pub corners: u32,
    /// DETECTED: corners found in the last frame before the cap.
    pub detected: u32,
    /// CYCLES: cycles of the last frame.
    pub cycles: u32,
    /// SIZE_ERRORS: frames with SHORT_FRAME or LONG_FRAME.
    pub size_errors: u32,
}

/// A STATUS value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CoreStatus(pub u32);

impl CoreStatus {
    /// A frame is in flight.
    pub fn busy(self) -> bool {
        self.0 & bits::STATUS_BUSY != 0
    }
    /// An end-of-frame record was sent.
    pub fn done(self) -> bool {
        self.0 & bits::STATUS_DONE != 0
    }
    /// The last frame's flags, as in the end-of-frame record (`harrier_sim::record::flags`).
    pub fn flags(self) -> u16 {
        ((self.0 >> bits::STATUS_FLAGS_SHIFT) as u16) & harrier_sim::record::flags::ALL
    }
}

/// Typed access to the core's registers, borrowed from its window.
#[derive(Debug, Clone, Copy)]
pub struct CoreRegs<'a> {
    win: &'a dyn RegisterWindow,
}

impl CoreRegs<'_> {
    /// Reads a register at one of `harrier_sim::regs::offset`.
    pub fn read(&self, off: u32) -> u32 {
        self.win.read32(off as usize)
    }
    /// Writes a register.
    pub fn write(&self, off: u32, value: u32) {
        self.win.write32(off as usize, value)
    }
}

/// One Harris core.
#[derive(Debug)]
pub struct HarrisCore {
    name: String,
    win: Box<dyn RegisterWindow>,
    identity: Identity,
}

impl HarrisCore {
    /// Wraps the core's register window and checks ID, VERSION (and CAPS if given)
    /// against the manifest's values.
    pub fn new(
        name: impl Into<String>,
        win: Box<dyn RegisterWindow>,
        expect_id: u32,
        expect_version: u32,
        expect_caps: Option<u32>,
    ) -> Result<Self> {
        let name = name.into();
        if win.size() < HIGHEST {
            return Err(DriverError::Window {
                device: name,
                size: win.size(),
                offset: HIGHEST,
            });
        }
        let r = CoreRegs { win: &*win };
        let id = r.read(offset::ID);
        let version = r.read(offset::VERSION);
        let caps = r.read(offset::CAPS);
        let max = r.read(offset::MAX_SIZE);
        if id != expect_id {
            return Err(DriverError::Identity {
                core: name,
                register: "ID",
                expected: expect_id,
                found: id,
            });
        }
        if version >> 16 != KNOWN_MAJOR {
            return Err(DriverError::UnsupportedVersion {
                core: name,
                found: version,
                known: KNOWN_MAJOR,
            });
        }
        if version != expect_version {
            return Err(DriverError::Identity {
                core: name,
                register: "VERSION",
                expected: expect_version,
                found: version,
            });
        }
        if let Some(expected) = expect_caps {
            if caps != expected {
                return Err(DriverError::Caps {
                    core: name,
                    expected,
                    found: caps,
                });
            }
        }
        Ok(HarrisCore {
            name,
            win,
            identity: Identity {
                id,
                version,
                caps,
                max_size: (max & 0xFFFF, max >> 16),
            },
        })
    }

    /// The registers.
    pub fn regs(&self) -> CoreRegs<'_> {
        CoreRegs { win: &*self.win }
    }

    /// What the core said it is when it was opened.
    pub fn identity(&self) -> Identity {
        self.identity
    }

    /// Checks a configuration against the spec and this build's MAX_SIZE.
    pub fn check_config(&self, cfg: &Config) -> Result<()> {
        let bad = |source| DriverError::Config {
            core: self.name.clone(),
            source,
        };
        cfg.validate_for_rtl().map_err(bad)?;
        if let Some(grid) = cfg.grid {
            if !self.identity.has_grid() {
                return Err(bad(harrier_sim::ConfigError::NoGrid { grid }));
            }
        }
        let (mw, mh) = self.identity.max_size;
        if cfg.width > mw || cfg.height > mh {
            return Err(bad(harrier_sim::ConfigError::Size {
                width: cfg.width,
                height: cfg.height,
                min: harrier_sim::spec::MIN_SIDE,
                max: mw.min(mh),
            }));
        }
        Ok(())
    }

    /// Writes WIDTH, HEIGHT, THRESHOLD, K, MAX_CORNERS and GRID (latched at the next
    /// frame's first pixel). The kernels are synthesis parameters, checked through CAPS;
    /// the grid through CAPS.GRID, then by reading GRID back (a build without it reads 0).
    pub fn configure(&mut self, cfg: &Config) -> Result<()> {
        self.check_config(cfg)?;
        let r = self.regs();
        r.write(offset::WIDTH, cfg.width);
        r.write(offset::HEIGHT, cfg.height);
        r.write(offset::THRESHOLD, cfg.threshold);
        r.write(offset::K, cfg.k);
        r.write(offset::MAX_CORNERS, cfg.max_corners);
        let word = harrier_sim::grid::register(cfg.grid);
        r.write(offset::GRID, word);
        match cfg.grid {
            Some(grid) if r.read(offset::GRID) != word => Err(DriverError::Config {
                core: self.name.clone(),
                source: harrier_sim::ConfigError::NoGrid { grid },
            }),
            _ => Ok(()),
        }
    }

    /// Sets CONTROL: ENABLE, and IRQ_EN if `irq`.
    pub fn enable(&mut self, irq: bool) {
        let v = bits::CONTROL_ENABLE | if irq { bits::CONTROL_IRQ_EN } else { 0 };
        self.regs().write(offset::CONTROL, v);
    }

    /// Clears CONTROL (no frames accepted, interrupt off) and STATUS.DONE.
    pub fn disable(&mut self) {
        let r = self.regs();
        r.write(offset::CONTROL, 0);
        r.write(offset::STATUS, bits::STATUS_DONE);
    }

    /// Abandons the frame in flight and empties the pipeline (CONTROL.SOFT_RESET, ENABLE
    /// clear); leaves the core disabled. Returns true if a frame was in flight: it is
    /// closed by an ABORTED end-of-frame record, queued behind the records already made,
    /// that goes out on S2MM like any other (SPEC.md §6). STATUS.DONE is left as it is.
    pub fn soft_reset(&mut self) -> bool {
        let r = self.regs();
        let busy = CoreStatus(r.read(offset::STATUS)).busy();
        r.write(offset::CONTROL, bits::CONTROL_SOFT_RESET);
        r.write(offset::CONTROL, 0);
        busy
    }

    /// Zeroes FRAMES and SIZE_ERRORS.
    pub fn clear_counters(&mut self) {
        let r = self.regs();
        let ctl = r.read(offset::CONTROL);
        r.write(offset::CONTROL, ctl | bits::CONTROL_CLEAR_COUNTERS);
    }

    /// STATUS.
    pub fn status(&self) -> CoreStatus {
        CoreStatus(self.regs().read(offset::STATUS))
    }

    /// Clears STATUS.DONE (and so the interrupt).
    pub fn clear_done(&mut self) {
        self.regs().write(offset::STATUS, bits::STATUS_DONE);
    }

    /// The counters.
    pub fn counters(&self) -> Counters {
        let r = self.regs();
        Counters {
            frames: r.read(offset::FRAMES),
            corners: r.read(offset::CORNERS),
            detected: r.read(offset::DETECTED),
            cycles: r.read(offset::CYCLES),
            size_errors: r.read(offset::SIZE_ERRORS),
        }
    }
}
