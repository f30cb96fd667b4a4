//! Sets `cfg(harrier_neon)` when the build targets 32-bit ARM with NEON enabled.
//!
//! Stable Rust compiles 32-bit ARM code for NEON under `-C target-feature=+neon` (the Zynq
//! build's `.cargo/config.toml`) but sets no `cfg(target_feature = "neon")` for it (the
//! feature is unstable on `arm`), so the fast path learns it from the flags cargo passes.

fn main() {
    println!("cargo:rustc-check-cfg=cfg(harrier_neon)");
    println!("cargo:rerun-if-env-changed=CARGO_ENCODED_RUSTFLAGS");
    let arch = std::env::var("CARGO_CFG_TARGET_ARCH").unwrap_or_default();
    let features = std::env::var("CARGO_CFG_TARGET_FEATURE").unwrap_or_default();
    let flags = std::env::var("CARGO_ENCODED_RUSTFLAGS").unwrap_or_default();
    let neon_flag = flags
        .split('\x1f')
        .flat_map(|f| f.split(','))
        .any(|f| f.trim_start_matches("target-feature=") == "+neon");
    if arch == "arm" && (neon_flag || features.split(',').any(|f| f == "neon")) {
        println!("cargo:rustc-cfg=harrier_neon");
    }
}
