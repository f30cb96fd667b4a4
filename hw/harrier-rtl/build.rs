//! Verilates hw/rtl/harris_core into OUT_DIR and links it with the C shim, when the
//! `rtl` feature is on. Needs `verilator` (5.x) and a C++ compiler on PATH.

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
    let mdir = out.join("obj_dir");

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
    let mut v = Command::new("verilator");
    v.args(["--cc", "--build", "-Wno-fatal", "-Wno-lint", "-Wno-style"])
        .args(["--top-module", "harris_core", "-O3", "--x-assign", "fast"])
        .arg(format!("-I{}", rtl.display()))
        .arg("--Mdir")
        .arg(&mdir)
        .args(["-j", &jobs])
        .args(["-MAKEFLAGS", "OPT_FAST=-O2 OPT_SLOW=-O1 OPT_GLOBAL=-O2"])
        .args(["-CFLAGS", "-fPIC"])
        .args(&sources);
    run(&mut v);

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
    let mut objs = Vec::new();
    for (src, obj) in [
        (manifest.join("csrc/shim.cpp"), out.join("shim.o")),
        (inc.join("verilated.cpp"), out.join("verilated.o")),
        (
            inc.join("verilated_threads.cpp"),
            out.join("verilated_threads.o"),
        ),
    ] {
        run(Command::new(&cxx)
            .args(["-O2", "-fPIC", "-std=c++17", "-faligned-new"])
            .arg("-I")
            .arg(&mdir)
            .arg("-I")
            .arg(&inc)
            .arg("-I")
            .arg(inc.join("vltstd"))
            .args(["-DVM_COVERAGE=0", "-DVM_SC=0", "-DVM_TRACE=0"])
            .arg("-c")
            .arg(&src)
            .arg("-o")
            .arg(&obj));
        objs.push(obj);
    }
    for (name, members) in [("harris_shim", &objs[..1]), ("harris_vlrt", &objs[1..])] {
        let lib = out.join(format!("lib{name}.a"));
        let _ = std::fs::remove_file(&lib);
        run(Command::new("ar").arg("rcs").arg(&lib).args(members));
    }

    println!("cargo:rustc-link-search=native={}", out.display());
    std::fs::copy(
        mdir.join("Vharris_core__ALL.a"),
        out.join("libharris_vmodel.a"),
    )
    .expect("copy the Verilated model library");
    println!("cargo:rustc-link-lib=static=harris_shim");
    println!("cargo:rustc-link-lib=static=harris_vmodel");
    println!("cargo:rustc-link-lib=static=harris_vlrt");
    println!("cargo:rustc-link-lib=dylib=stdc++");
    println!("cargo:rustc-link-lib=dylib=pthread");
}
