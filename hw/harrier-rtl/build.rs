//! Verilates hw/rtl/harris_core into OUT_DIR and links it with the C shim, when the
//! `rtl` feature is on: twice, once per NMS architecture (NMS_LOG = 1 and 0), both with
//! the per-cell grid (GRID = 1). Needs
//! `verilator` (5.x) and a C++ compiler on PATH.

use std::env;
use std::path::{Path, PathBuf};
use std::process::Command;

fn run(cmd: &mut Command) {
    let status = cmd
        .status()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e} (is it installed?)"));
    assert!(status.success(), "{cmd:?} failed: {status}");
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=csrc/shim.cpp");
    if env::var_os("CARGO_FEATURE_RTL").is_none() {
        return;
    }
    let manifest = PathBuf::from(env::var("CARGO_MANIFEST_DIR").unwrap());
    let rtl = manifest.join("../rtl").canonicalize().expect("hw/rtl");
    let out = PathBuf::from(env::var("OUT_DIR").unwrap());

    let mut sources: Vec<PathBuf> = std::fs::read_dir(&rtl)
        .expect("read hw/rtl")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "v"))
        .collect();
    sources.sort();
    for p in std::fs::read_dir(&rtl).unwrap() {
        println!("cargo:rerun-if-changed={}", p.unwrap().path().display());
    }

    let jobs = env::var("NUM_JOBS").unwrap_or_else(|_| "2".into());
    let root = String::from_utf8(
        Command::new("verilator")
            .arg("--getenv")
            .arg("VERILATOR_ROOT")
            .output()
            .expect("verilator --getenv")
            .stdout,
    )
    .unwrap();
    let inc = Path::new(root.trim()).join("include");
    let cxx = env::var("CXX").unwrap_or_else(|_| "g++".into());
    let compile = |src: &Path, obj: &Path, mdir: &Path, defines: &[String]| {
        run(Command::new(&cxx)
            .args(["-O2", "-fPIC", "-std=c++17", "-faligned-new"])
            .arg("-I")
            .arg(mdir)
            .arg("-I")
            .arg(&inc)
            .arg("-I")
            .arg(inc.join("vltstd"))
            .args(["-DVM_COVERAGE=0", "-DVM_SC=0", "-DVM_TRACE=0"])
            .args(defines)
            .arg("-c")
            .arg(src)
            .arg("-o")
            .arg(obj));
    };
    let archive = |name: &str, members: &[PathBuf]| {
        let lib = out.join(format!("lib{name}.a"));
        let _ = std::fs::remove_file(&lib);
        run(Command::new("ar").arg("rcs").arg(&lib).args(members));
        println!("cargo:rustc-link-lib=static={name}");
    };
    println!("cargo:rustc-link-search=native={}", out.display());

    // Two builds of the core: the default (logarithmic NMS) behind hc_*, and the
    // factored NMS (NMS_LOG = 0) behind hcf_*; each its own Verilated class.
    for (class, prefix, nms_log) in [("Vharris_core", "hc_", 1), ("Vharris_core_nmsf", "hcf_", 0)] {
        let mdir = out.join(format!("obj_{class}"));
        let mut v = Command::new("verilator");
        v.args(["--cc", "--build", "-Wno-fatal", "-Wno-lint", "-Wno-style"])
            .args(["--top-module", "harris_core", "-O3", "--x-assign", "fast"])
            .args(["--prefix", class])
            .arg(format!("-GNMS_LOG={nms_log}"))
            // the per-cell grid built in: every test runs it (frames without a grid pass
            // through it), the grid's co-simulation uses it
            .arg("-GGRID=1")
            .arg(format!("-I{}", rtl.display()))
            .arg("--Mdir")
            .arg(&mdir)
            .args(["-j", &jobs])
            .args(["-MAKEFLAGS", "OPT_FAST=-O2 OPT_SLOW=-O1 OPT_GLOBAL=-O2"])
            .args(["-CFLAGS", "-fPIC"])
            .args(&sources);
        run(&mut v);
        let shim = out.join(format!("shim_{class}.o"));
        compile(
            &manifest.join("csrc/shim.cpp"),
            &shim,
            &mdir,
            &[
                format!("-DVTOP={class}"),
                format!("-DHC(name)={prefix}##name"),
            ],
        );
        archive(&format!("harris_shim_{class}"), &[shim]);
        let model = out.join(format!("lib{class}_model.a"));
        std::fs::copy(mdir.join(format!("{class}__ALL.a")), &model)
            .expect("copy the Verilated model library");
        println!("cargo:rustc-link-lib=static={class}_model");
    }

    // The Verilator runtime, once for both (any build's obj_dir has its config header).
    let mdir = out.join("obj_Vharris_core");
    let mut runtime = Vec::new();
    for name in ["verilated", "verilated_threads"] {
        let obj = out.join(format!("{name}.o"));
        compile(&inc.join(format!("{name}.cpp")), &obj, &mdir, &[]);
        runtime.push(obj);
    }
    archive("harris_vlrt", &runtime);
    println!("cargo:rustc-link-lib=dylib=stdc++");
    println!("cargo:rustc-link-lib=dylib=pthread");
}
