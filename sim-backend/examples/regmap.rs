//! Prints or writes the generated register-map files and the latency header
//! (`hw/rtl/harris_latency.vh`, from `spec::LATENCY_PARTS`); `--write` updates them in place.

use std::path::Path;

const BEGIN: &str = "<!-- BEGIN REGMAP (generated from sim-backend/src/regs.rs) -->\n";
const END: &str = "<!-- END REGMAP -->";

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let vh = root.join("hw/rtl/harris_regs.vh");
    let spec = root.join("hw/SPEC.md");
    let header = harrier_sim::regs::verilog_header();
    let table = harrier_sim::regs::markdown_table();
    let lat_vh = root.join("hw/rtl/harris_latency.vh");
    let latency = harrier_sim::spec::verilog_latency_header();
    if std::env::args().any(|a| a == "--write") {
        std::fs::write(&vh, header).expect("write harris_regs.vh");
        std::fs::write(&lat_vh, latency).expect("write harris_latency.vh");
        let text = std::fs::read_to_string(&spec).expect("read SPEC.md");
        let (head, rest) = text.split_once(BEGIN).expect("BEGIN marker in SPEC.md");
        let (_, tail) = rest.split_once(END).expect("END marker in SPEC.md");
        std::fs::write(&spec, format!("{head}{BEGIN}{table}{END}{tail}")).expect("write SPEC.md");
        println!(
            "wrote {}, {} and {}",
            vh.display(),
            lat_vh.display(),
            spec.display()
        );
    } else {
        print!("{header}\n{latency}\n{table}");
    }
}
