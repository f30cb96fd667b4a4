//! The model as a [`Platform`]: register windows, interrupts and DMA buffers handed to the
//! driver, each device claimed once.

use super::*;

/// Ownership of one model device; released on drop.
#[derive(Debug)]
pub(super) struct Claim {
    pub(super) open: Arc<Mutex<HashSet<String>>>,
    pub(super) name: String,
}

impl Drop for Claim {
    fn drop(&mut self) {
        lock(&self.open).remove(&self.name);
    }
}

pub(super) fn not_found(kind: &'static str, name: &str) -> DriverError {
    DriverError::NotFound {
        kind,
        name: name.into(),
        root: PathBuf::from("<device model>"),
    }
}

impl Platform for DeviceModel {
    fn check_pl(&self, expected_hz: u64) -> Result<()> {
        let pl = lock(&self.shared.pl).clone();
        if pl.state != "operating" {
            return Err(DriverError::PlNotReady {
                what: format!("FPGA manager fpga0 is in state {:?}", pl.state),
                fix: "load the bitstream first (`harrier load`)",
            });
        }
        if !crate::os::pl::rate_matches(pl.clock_hz, expected_hz) {
            return Err(DriverError::PlNotReady {
                what: format!(
                    "fclk0 runs at {} Hz, the manifest's pl_clock_hz is {expected_hz}",
                    pl.clock_hz
                ),
                fix: "set FCLK0's rate (overlay `assigned-clock-rates`)",
            });
        }
        Ok(())
    }

    fn open_uio(&self, name: &str) -> Result<UioHandle> {
        let (slot, device, line) = self
            .shared
            .slots
            .iter()
            .find_map(|s| {
                if s.dma_uio == name {
                    Some((s, Device::Dma, 0))
                } else if s.core_uio == name {
                    Some((s, Device::Core, 1))
                } else {
                    None
                }
            })
            .ok_or_else(|| not_found("UIO device", name))?;
        let claim = self.claim(name)?;
        let seen = slot.with(|st, _| st.irq[line].count);
        Ok(UioHandle {
            regs: Box::new(ModelWindow {
                slot: slot.clone(),
                device,
                name: name.into(),
                _claim: claim.clone(),
            }),
            irq: Box::new(ModelIrq {
                slot: slot.clone(),
                line,
                seen,
                _claim: claim,
            }),
        })
    }

    fn open_buffer(&self, name: &str) -> Result<Box<dyn DmaMemory>> {
        let (phys, size) = lock(&self.shared.ddr)
            .regions
            .iter()
            .find(|r| r.name == name)
            .map(|r| (r.phys, r.data.len()))
            .ok_or_else(|| not_found("u-dma-buf buffer", name))?;
        let claim = self.claim(name)?;
        Ok(Box::new(ModelBuffer {
            ddr: self.shared.ddr.clone(),
            name: name.into(),
            phys,
            size,
            _claim: claim,
        }))
    }
}

/// A model core's register window.
#[derive(Debug)]
pub(super) struct ModelWindow {
    pub(super) slot: Arc<Slot>,
    pub(super) device: Device,
    pub(super) name: String,
    pub(super) _claim: Arc<Claim>,
}

impl RegisterWindow for ModelWindow {
    fn name(&self) -> &str {
        &self.name
    }

    fn size(&self) -> usize {
        match self.device {
            Device::Dma => 0x1_0000,
            Device::Core => regs::WINDOW_BYTES as usize,
        }
    }

    fn read32(&self, offset: usize) -> u32 {
        let _model = cost::guard();
        assert!(
            offset % 4 == 0 && offset < self.size(),
            "{}: offset {offset:#x}",
            self.name
        );
        if !self.slot.pl_alive(&self.name, offset) {
            return 0;
        }
        self.slot.with(|st, _| {
            let v = match self.device {
                Device::Dma => st.read_dma(offset),
                Device::Core => st.read_core(offset),
            };
            st.log(self.device, false, offset, v);
            v
        })
    }

    fn write32(&self, offset: usize, value: u32) {
        let _model = cost::guard();
        assert!(
            offset % 4 == 0 && offset < self.size(),
            "{}: offset {offset:#x}",
            self.name
        );
        if !self.slot.pl_alive(&self.name, offset) {
            return;
        }
        self.slot.with(|st, ddr| {
            st.log(self.device, true, offset, value);
            match self.device {
                Device::Dma => st.write_dma(offset, value, ddr),
                Device::Core => st.write_core(offset, value, ddr),
            }
        })
    }
}

/// A model core's interrupt, as `uio_pdrv_genirq` gives it.
#[derive(Debug)]
pub(super) struct ModelIrq {
    pub(super) slot: Arc<Slot>,
    pub(super) line: usize,
    pub(super) seen: u32,
    pub(super) _claim: Arc<Claim>,
}

impl Interrupt for ModelIrq {
    fn enable(&mut self) -> Result<()> {
        let _model = cost::guard();
        self.slot.with(|st, _| st.irq[self.line].enabled = true);
        Ok(())
    }

    fn wait(&mut self, timeout: Duration) -> Result<Option<u32>> {
        let _model = cost::guard();
        let deadline = Instant::now() + timeout;
        let slot = &*self.slot;
        let mut st = lock(&slot.state);
        loop {
            st.advance(&slot.ddr);
            if st.update_irqs() {
                slot.cond.notify_all();
            }
            let count = st.irq[self.line].count;
            if count != self.seen {
                self.seen = count;
                return Ok(Some(count));
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            let until = match st.next_event() {
                Some(at) if at > now => at.min(deadline),
                Some(_) => now + Duration::from_micros(10),
                None => deadline,
            };
            st = slot
                .cond
                .wait_timeout(st, until.saturating_duration_since(now))
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }
}

/// A region of the model's DDR.
#[derive(Debug)]
pub(super) struct ModelBuffer {
    pub(super) ddr: Arc<Mutex<Ddr>>,
    pub(super) name: String,
    pub(super) phys: u64,
    pub(super) size: usize,
    pub(super) _claim: Arc<Claim>,
}

impl ModelBuffer {
    pub(super) fn region<'a>(&self, d: &'a mut Ddr) -> &'a mut Region {
        d.regions
            .iter_mut()
            .find(|r| r.phys == self.phys)
            .expect("regions are never removed")
    }
}

impl DmaMemory for ModelBuffer {
    fn name(&self) -> &str {
        &self.name
    }

    fn phys_addr(&self) -> u64 {
        self.phys
    }

    fn size(&self) -> usize {
        self.size
    }

    fn read(&self, offset: usize, out: &mut [u8]) -> Result<()> {
        // The copy is the host's (a memcpy from the mapping on a board); the checks are
        // the model's.
        let model = cost::guard();
        let mut d = lock(&self.ddr);
        let r = self.region(&mut d);
        let stale = Region::any(&r.dev_dirty, offset, out.len());
        drop(model);
        out.copy_from_slice(&r.data[offset..offset + out.len()]);
        let _model = cost::guard();
        if stale {
            d.violations
                .push(format!("CPU read {} before sync_for_cpu", self.name));
        }
        drop(d);
        Ok(())
    }

    fn read_in_place(&self, offset: usize, len: usize, f: &mut dyn FnMut(&[u8])) -> Result<usize> {
        // As `read`, but `f` reads the region where it is (the mapping's bytes on a
        // board); the lock and the checks are the model's.
        let model = cost::guard();
        let mut d = lock(&self.ddr);
        let r = self.region(&mut d);
        let stale = Region::any(&r.dev_dirty, offset, len);
        drop(model);
        f(&r.data[offset..offset + len]);
        let _model = cost::guard();
        if stale {
            d.violations
                .push(format!("CPU read {} before sync_for_cpu", self.name));
        }
        drop(d);
        Ok(0)
    }

    fn write(&mut self, offset: usize, data: &[u8]) -> Result<()> {
        let model = cost::guard();
        let mut d = lock(&self.ddr);
        let r = self.region(&mut d);
        drop(model);
        r.data[offset..offset + data.len()].copy_from_slice(data);
        let _model = cost::guard();
        Region::mark(&mut r.cpu_dirty, offset, data.len(), true);
        drop(d);
        Ok(())
    }

    fn sync_for_device(&mut self, offset: usize, len: usize, _dir: Direction) -> Result<()> {
        let _model = cost::guard();
        let mut d = lock(&self.ddr);
        let r = self.region(&mut d);
        // A clean (to the device) or an invalidate (before it writes): no dirty line left.
        Region::mark(&mut r.cpu_dirty, offset, len, false);
        Ok(())
    }

    fn sync_for_cpu(&mut self, offset: usize, len: usize) -> Result<()> {
        let _model = cost::guard();
        let mut d = lock(&self.ddr);
        let r = self.region(&mut d);
        Region::mark(&mut r.dev_dirty, offset, len, false);
        Ok(())
    }
}
