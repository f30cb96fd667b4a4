//! The only `unsafe` of the crate: the C shim around the Verilated model (csrc/shim.cpp).

/// Input pins for one clock cycle (layout shared with `struct HcIn` in the shim).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct HcIn {
    pub rst: u32,
    pub s_tdata: u32,
    pub s_tvalid: u32,
    pub s_tlast: u32,
    pub m_tready: u32,
    pub awaddr: u32,
    pub awvalid: u32,
    pub wdata: u32,
    pub wstrb: u32,
    pub wvalid: u32,
    pub bready: u32,
    pub araddr: u32,
    pub arvalid: u32,
    pub rready: u32,
}

/// Output pins after a rising edge (layout shared with `struct HcOut`).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct HcOut {
    pub m_tdata: u64,
    pub s_tready: u32,
    pub m_tvalid: u32,
    pub m_tlast: u32,
    pub m_tkeep: u32,
    pub awready: u32,
    pub wready: u32,
    pub bvalid: u32,
    pub bresp: u32,
    pub arready: u32,
    pub rdata: u32,
    pub rvalid: u32,
    pub rresp: u32,
    pub irq: u32,
}

/// Stage outputs of one cycle (layout shared with `struct HcTaps`).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct HcTaps {
    pub tag_i: u64,
    pub tag_s: u64,
    pub tag_r: u64,
    pub ix: i32,
    pub iy: i32,
    pub sxx: i32,
    pub syy: i32,
    pub sxy: i32,
    pub score: i32,
    pub ce: u32,
}

#[cfg(feature = "rtl")]
mod imp {
    use super::{HcIn, HcOut, HcTaps};
    use crate::Nms;
    use std::ffi::c_void;

    extern "C" {
        fn hc_new() -> *mut c_void;
        fn hc_free(h: *mut c_void);
        fn hc_step(h: *mut c_void, inp: *const HcIn, out: *mut HcOut);
        fn hc_step_taps(h: *mut c_void, inp: *const HcIn, out: *mut HcOut, taps: *mut HcTaps);
        fn hcf_new() -> *mut c_void;
        fn hcf_free(h: *mut c_void);
        fn hcf_step(h: *mut c_void, inp: *const HcIn, out: *mut HcOut);
        fn hcf_step_taps(h: *mut c_void, inp: *const HcIn, out: *mut HcOut, taps: *mut HcTaps);
    }

    /// One build's entry points (the shim compiled for that build's class).
    #[derive(Debug)]
    struct Build {
        new: unsafe extern "C" fn() -> *mut c_void,
        free: unsafe extern "C" fn(*mut c_void),
        step: unsafe extern "C" fn(*mut c_void, *const HcIn, *mut HcOut),
        step_taps: unsafe extern "C" fn(*mut c_void, *const HcIn, *mut HcOut, *mut HcTaps),
    }

    const LOGARITHMIC: Build = Build {
        new: hc_new,
        free: hc_free,
        step: hc_step,
        step_taps: hc_step_taps,
    };
    const FACTORED: Build = Build {
        new: hcf_new,
        free: hcf_free,
        step: hcf_step,
        step_taps: hcf_step_taps,
    };

    /// Owns one Verilated `harris_core` instance.
    #[derive(Debug)]
    pub(crate) struct Model {
        handle: *mut c_void,
        build: &'static Build,
    }

    impl Model {
        pub(crate) fn new(nms: Nms) -> Option<Model> {
            let build = match nms {
                Nms::Logarithmic => &LOGARITHMIC,
                Nms::Factored => &FACTORED,
            };
            // SAFETY: the shim's *_new has no preconditions; it returns a fresh heap
            // object or aborts.
            let handle = unsafe { (build.new)() };
            (!handle.is_null()).then_some(Model { handle, build })
        }

        /// One clock cycle: apply `inp`, evaluate the rising edge, return the outputs.
        pub(crate) fn step(&mut self, inp: &HcIn) -> HcOut {
            let mut out = HcOut::default();
            // SAFETY: `handle` came from this build's *_new and is freed only in Drop;
            // `&mut self` gives exclusive use; both structs are repr(C) with the shim's
            // layout and live for the call.
            unsafe { (self.build.step)(self.handle, inp, &mut out) };
            out
        }

        /// [`Model::step`], also sampling the stage outputs before the edge.
        pub(crate) fn step_taps(&mut self, inp: &HcIn, taps: &mut HcTaps) -> HcOut {
            let mut out = HcOut::default();
            // SAFETY: as in `step`; `taps` is a live, exclusive repr(C) struct too.
            unsafe { (self.build.step_taps)(self.handle, inp, &mut out, taps) };
            out
        }
    }

    impl Drop for Model {
        fn drop(&mut self) {
            // SAFETY: `handle` came from this build's *_new and is freed exactly once,
            // here, by the same build.
            unsafe { (self.build.free)(self.handle) };
        }
    }
}

#[cfg(not(feature = "rtl"))]
mod imp {
    use super::{HcIn, HcOut, HcTaps};
    use crate::Nms;

    /// Stand-in when the crate is built without the `rtl` feature.
    #[derive(Debug)]
    pub(crate) struct Model;

    impl Model {
        pub(crate) fn new(_nms: Nms) -> Option<Model> {
            None
        }

        pub(crate) fn step(&mut self, _inp: &HcIn) -> HcOut {
            HcOut::default()
        }

        pub(crate) fn step_taps(&mut self, _inp: &HcIn, _taps: &mut HcTaps) -> HcOut {
            HcOut::default()
        }
    }
}

pub(crate) use imp::Model;
