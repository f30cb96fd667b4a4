//! The generated register-map files match `src/regs.rs`, and the RTL's latency header
//! matches `spec::LATENCY_PARTS` (regenerate: `cargo run -p harrier-sim --example regmap -- --write`).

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

#[test]
fn latency_header_is_current() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../hw/rtl/harris_latency.vh");
    let on_disk = std::fs::read_to_string(path).expect("hw/rtl/harris_latency.vh");
    assert_eq!(
        on_disk,
        harrier_sim::spec::verilog_latency_header(),
        "regenerate harris_latency.vh"
    );
}

/// The RTL composes the same parts: harris_core sums every LATENCY_ constant of the header
/// (its elaboration stops unless the sum is SPEC_PIPE_LATENCY), and each stage module whose
/// tag delay is its latency takes its own constant.
#[test]
fn rtl_composes_every_latency_part() {
    let rtl = concat!(env!("CARGO_MANIFEST_DIR"), "/../hw/rtl");
    let core = std::fs::read_to_string(format!("{rtl}/harris_core.v")).expect("harris_core.v");
    let start = core
        .find("localparam integer DATAPATH_LATENCY")
        .expect("DATAPATH_LATENCY in harris_core.v");
    let end = start
        + core[start..]
            .find("SPEC_PIPE_LATENCY) begin")
            .expect("the drift check in harris_core.v");
    let sum = &core[start..end];
    for p in harrier_sim::spec::LATENCY_PARTS {
        let name = format!("LATENCY_{}", p.name);
        assert_eq!(
            sum.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
                .filter(|t| *t == name)
                .count(),
            1,
            "harris_core.v's PIPE_LATENCY must sum {name} once"
        );
    }
    for (module, part) in [
        ("harris_deriv", "DERIV"),
        ("harris_products", "PRODUCTS"),
        ("harris_smooth", "SMOOTH"),
        ("harris_score", "SCORE"),
    ] {
        let text = std::fs::read_to_string(format!("{rtl}/{module}.v")).expect(module);
        assert!(
            text.contains(&format!("localparam integer LATENCY = LATENCY_{part}")),
            "{module}.v takes its LATENCY from harris_latency.vh"
        );
    }
}
