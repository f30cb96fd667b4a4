//! The generated register-map files match `src/regs.rs`
//! (regenerate: `cargo run -p harrier-sim --example regmap -- --write`).

#[test]
fn verilog_header_is_current() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../hw/rtl/harris_regs.vh");
    let on_disk = std::fs::read_to_string(path).expect("hw/rtl/harris_regs.vh");
    assert_eq!(
        on_disk,
        harrier_sim::regs::verilog_header(),
        "regenerate harris_regs.vh"
    );
}

#[test]
fn spec_table_is_current() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../hw/SPEC.md");
    let spec = std::fs::read_to_string(path).expect("hw/SPEC.md");
    assert!(
        spec.contains(&harrier_sim::regs::markdown_table()),
        "regenerate the register table in SPEC.md"
    );
}
