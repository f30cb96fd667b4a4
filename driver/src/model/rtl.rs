//! The Verilated `harris_core` (hw/rtl, through `harrier-rtl`) behind the device model's
//! register window: the driver's register sequences run against the real register file
//! and the real streams. The Verilated model is single-threaded (not `Send`), so it lives
//! on its own thread and the emulator talks to it over channels.

use std::sync::mpsc::{channel, Receiver, Sender};
use std::thread::JoinHandle;

use harrier_rtl::{RtlCore, RtlError, Stall};
use harrier_sim::regs::{bits, offset};

use super::CoreEmulator;

enum Req {
    Read(u32),
    Write(u32, u32),
    Stream(Vec<u8>),
    Feed(Vec<u8>),
    TakeOutput,
    Irq,
    Stop,
}

enum Resp {
    Value(u32),
    Done,
    Output(Option<Vec<u8>>),
    Level(bool),
}

/// A Verilated Harris core as a [`CoreEmulator`].
#[derive(Debug)]
pub struct RtlEmulator {
    tx: Sender<Req>,
    rx: Receiver<Resp>,
    thread: Option<JoinHandle<()>>,
}

impl RtlEmulator {
    /// Starts a Verilated core after its reset. Fails with [`RtlError::NotBuilt`] when
    /// harrier-rtl was built without Verilator.
    pub fn new() -> Result<RtlEmulator, RtlError> {
        let (tx, req_rx) = channel::<Req>();
        let (resp_tx, rx) = channel::<Resp>();
        let (ready_tx, ready_rx) = channel::<Result<(), RtlError>>();
        let thread = std::thread::Builder::new()
            .name("harris-core-rtl".into())
            .spawn(move || {
                let mut core = match RtlCore::new() {
                    Ok(c) => {
                        let _ = ready_tx.send(Ok(()));
                        c
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return;
                    }
                };
                // What m_axis sent outside a stream: the records a SOFT_RESET closed.
                let mut held: Option<Vec<u8>> = None;
                while let Ok(req) = req_rx.recv() {
                    let resp = match req {
                        // A bus error would be an RTL bug; the model reads it as 0.
                        Req::Read(off) => Resp::Value(core.read_reg(off).unwrap_or(0)),
                        Req::Write(off, v) => {
                            let soft = off == offset::CONTROL && v & bits::CONTROL_SOFT_RESET != 0;
                            let busy = soft
                                && core.read_reg(offset::STATUS).unwrap_or(0) & bits::STATUS_BUSY
                                    != 0;
                            let _ = core.write_reg(off, v);
                            // The RTL decides what comes out (an ABORTED end-of-frame record
                            // behind the queued records); m_axis is taken up to its TLAST.
                            if busy {
                                held = core.read_output().ok();
                            }
                            Resp::Done
                        }
                        // A transfer cut before TLAST. feed_beats drops what m_axis sends
                        // meanwhile: the model feeds fewer beats than any corner needs.
                        Req::Feed(data) => {
                            let _ = core.feed_beats(&data, false);
                            Resp::Done
                        }
                        Req::TakeOutput => Resp::Output(held.take()),
                        // No output within the bridge's cycle budget: the core never
                        // finishes this frame (as far as the DMA can tell).
                        Req::Stream(data) => {
                            Resp::Output(core.run_stream(&data, &Stall::NONE).ok().map(|r| r.bytes))
                        }
                        Req::Irq => Resp::Level(core.irq()),
                        Req::Stop => break,
                    };
                    if resp_tx.send(resp).is_err() {
                        break;
                    }
                }
            })
            .expect("spawn the RTL thread");
        ready_rx.recv().expect("the RTL thread answers")?;
        Ok(RtlEmulator {
            tx,
            rx,
            thread: Some(thread),
        })
    }

    fn ask(&mut self, req: Req) -> Resp {
        self.tx.send(req).expect("the RTL thread is alive");
        self.rx.recv().expect("the RTL thread answers")
    }
}

impl Drop for RtlEmulator {
    fn drop(&mut self) {
        let _ = self.tx.send(Req::Stop);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl CoreEmulator for RtlEmulator {
    fn read32(&mut self, off: u32) -> u32 {
        match self.ask(Req::Read(off)) {
            Resp::Value(v) => v,
            _ => unreachable!("a read answers a value"),
        }
    }

    fn write32(&mut self, off: u32, value: u32) {
        self.ask(Req::Write(off, value));
    }

    fn ready(&mut self) -> bool {
        self.read32(offset::CONTROL) & bits::CONTROL_ENABLE != 0
            && self.read32(offset::STATUS) & bits::STATUS_BUSY == 0
    }

    fn stream(&mut self, data: &[u8]) -> Option<Vec<u8>> {
        match self.ask(Req::Stream(data.to_vec())) {
            Resp::Output(o) => o,
            _ => unreachable!("a stream answers its output"),
        }
    }

    fn feed(&mut self, data: &[u8]) {
        self.ask(Req::Feed(data.to_vec()));
    }

    fn take_output(&mut self) -> Option<Vec<u8>> {
        match self.ask(Req::TakeOutput) {
            Resp::Output(o) => o,
            _ => unreachable!("a take answers its output"),
        }
    }

    fn irq(&mut self) -> bool {
        match self.ask(Req::Irq) {
            Resp::Level(l) => l,
            _ => unreachable!("an irq query answers a level"),
        }
    }
}
