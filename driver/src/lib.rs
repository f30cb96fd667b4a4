//! # harrier-driver
//!
//! The Linux-side driver of the harrier cores. Not written yet: see issue 4. The record
//! decoder it will use is [`harrier_sim::record::decode_frame`].
