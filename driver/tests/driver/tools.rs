//! `harrier probe` and `harrier load` as library functions, against fake sysfs trees and
//! on this machine (not a Zynq: clear errors, never a panic).

use std::path::Path;

use harrier_driver::fpga::{self, FpgaPaths, SYNC_WORD};
use harrier_driver::probe::probe;
use harrier_driver::{DriverError, Manifest};

use crate::helpers::*;

/// A small synthetic `.bit`: the Xilinx header, dummy words, the sync word, more words.
fn fake_bit(part: &str) -> (Vec<u8>, Vec<u8>) {
    let mut data = vec![0xFF; 8];
    data.extend_from_slice(&[0x00, 0x00, 0x00, 0xBB, 0x11, 0x22, 0x00, 0x44]);
    data.extend_from_slice(&SYNC_WORD);
    data.extend_from_slice(&[0x20, 0x00, 0x00, 0x00, 0x30, 0x01, 0x20, 0x01]);
    let mut f = vec![
        0x00, 0x09, 0x0F, 0xF0, 0x0F, 0xF0, 0x0F, 0xF0, 0x0F, 0xF0, 0x00, 0x00, 0x01,
    ];
    for (k, v) in [
        (b'a', "harrier_top;UserID=0XFFFFFFFF"),
        (b'b', part),
        (b'c', "2026/12/12"),
        (b'd', "05:00:00"),
    ] {
        f.push(k);
        f.extend_from_slice(&((v.len() + 1) as u16).to_be_bytes());
        f.extend_from_slice(v.as_bytes());
        f.push(0);
    }
    f.push(b'e');
    f.extend_from_slice(&(data.len() as u32).to_be_bytes());
    f.extend_from_slice(&data);
    (f, data)
}

/// A compiled overlay's bytes as far as `reload` reads them: the DTB magic, and in its
/// strings the `firmware-name` of an FPGA-region fragment if `region`.
fn fake_dtbo(region: bool) -> Vec<u8> {
    let mut b = vec![0xD0, 0x0D, 0xFE, 0xED, 0, 0, 0, 8];
    b.extend_from_slice(if region {
        b"target\0firmware-name\0compatible\0"
    } else {
        b"target\0compatible\0"
    });
    b
}

fn paths(fs: &FakeSys) -> FpgaPaths {
    FpgaPaths {
        sysfs_root: fs.sys(),
        firmware_dir: fs.firmware(),
        manager: "fpga0".into(),
    }
}

#[test]
fn load_converts_a_bit_file_and_drives_the_fpga_manager() {
    let fs = FakeSys::new();
    let mgr = fs.add_fpga_manager("operating");
    let (bit, data) = fake_bit("7z020clg400");
    let bit_path = fs.dir.path().join("harrier_z7020.bit");
    std::fs::write(&bit_path, &bit).unwrap();
    let r = fpga::load(&paths(&fs), &bit_path).unwrap();
    assert_eq!(r.state, "operating");
    assert_eq!(r.bit_header.as_ref().unwrap().part, "7z020clg400");
    assert_eq!(read(mgr.join("flags")), "0", "flags are always set (full)");
    assert_eq!(read(mgr.join("firmware")), "harrier_z7020.bin");
    let bin = std::fs::read(fs.firmware().join("harrier_z7020.bin")).unwrap();
    assert_eq!(bin.len(), data.len());
    assert_eq!(
        &bin[16..20],
        &[0x66, 0x55, 0x99, 0xAA],
        "words byte-swapped"
    );
    assert!(r.to_string().contains("7z020clg400"));

    // A .bin goes as it is.
    let bin_path = fs.dir.path().join("other.bin");
    std::fs::write(&bin_path, &bin).unwrap();
    let r = fpga::load(&paths(&fs), &bin_path).unwrap();
    assert!(r.bit_header.is_none());
    assert_eq!(std::fs::read(fs.firmware().join("other.bin")).unwrap(), bin);
}

#[test]
fn load_refuses_bad_files_and_reports_a_failed_load() {
    let fs = FakeSys::new();
    let mgr = fs.add_fpga_manager("operating");
    let p = fs.dir.path();
    let (bit, data) = fake_bit("7z100ffg900");
    std::fs::write(p.join("cut.bit"), &bit[..bit.len() - 5]).unwrap();
    std::fs::write(p.join("raw.bin"), &data).unwrap();
    std::fs::write(p.join("junk.bin"), [1u8; 64]).unwrap();
    for (f, needle) in [
        ("cut.bit", "claims"),
        ("raw.bin", "byte-swapped"),
        ("junk.bin", "no sync word"),
        ("absent.bit", "absent.bit"),
    ] {
        let e = fpga::load(&paths(&fs), &p.join(f)).unwrap_err();
        assert!(e.to_string().contains(needle), "{f}: {e}");
    }
    std::fs::write(p.join("good.bit"), &bit).unwrap();
    std::fs::write(mgr.join("state"), "write error\n").unwrap();
    match fpga::load(&paths(&fs), &p.join("good.bit")) {
        Err(DriverError::FpgaState { state, .. }) => assert_eq!(state, "write error"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn load_off_a_zynq_is_a_clear_error() {
    let fs = FakeSys::new();
    match fpga::load(&paths(&fs), Path::new("whatever.bit")) {
        Err(e @ DriverError::NotFound { .. }) => {
            assert!(e.to_string().contains("FPGA manager"), "{e}")
        }
        other => panic!("{other:?}"),
    }
    // The real machine (a CI runner is not a Zynq): an error, not a panic.
    if !Path::new("/sys/class/fpga_manager/fpga0").exists() {
        assert!(fpga::load(&FpgaPaths::default(), Path::new("harrier.bit")).is_err());
    }
}

#[test]
fn probe_reports_what_is_there_and_what_is_missing() {
    let m = Manifest::model(5);
    let fs = FakeSys::new();
    fs.add_manifest(&m);
    let r = probe(&fs.sys(), &fs.dev(), Some(&m));
    assert!(r.is_complete(), "{r}");
    assert_eq!(r.exit_code(), 0);
    assert_eq!(r.uio.len(), 10);
    assert_eq!(r.buffers.len(), 10);
    assert_eq!(
        r.fpga_managers,
        [("fpga0".to_string(), "operating".to_string())]
    );
    assert!(r.cores.iter().all(|c| c.complete()));
    let text = r.to_string();
    assert!(
        text.contains("harrier-dma4") && text.contains("present"),
        "{text}"
    );

    std::fs::remove_dir_all(fs.sys().join("class/uio/uio5")).unwrap(); // core2's DMA
    let r = probe(&fs.sys(), &fs.dev(), Some(&m));
    assert_eq!(r.exit_code(), 2);
    assert_eq!(r.missing, ["core2: UIO device \"harrier-dma2\""]);
    assert!(r.to_string().contains("INCOMPLETE"));
}

#[test]
fn probe_off_a_zynq_says_so_without_panicking() {
    let fs = FakeSys::new();
    let m = Manifest::model(5);
    let r = probe(&fs.sys(), &fs.dev(), Some(&m));
    assert!(!r.is_complete());
    assert_eq!(r.exit_code(), 2);
    let text = r.to_string();
    assert!(text.contains("no UIO class"), "{text}");
    assert!(text.contains("no FPGA manager"), "{text}");
    // And on this machine's real /sys.
    let r = probe(Path::new("/sys"), Path::new("/dev"), Some(&m));
    let _ = r.to_string();
    if !Path::new("/sys/class/uio").exists() {
        assert_ne!(r.exit_code(), 0);
    }
}

#[test]
fn the_shipped_manifest_is_probed_by_name() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../bitstreams/manifest.toml");
    let m = Manifest::load(&path).unwrap();
    let fs = FakeSys::new();
    fs.add_manifest(&m);
    assert!(probe(&fs.sys(), &fs.dev(), Some(&m)).is_complete());
    assert_eq!(
        m.bitstream_path(&path),
        path.parent().unwrap().join("harrier_mini-itx.bin")
    );
}

#[test]
fn an_overlay_is_applied_through_configfs() {
    for dtbocfg in [false, true] {
        let fs = FakeSys::new();
        let cfg = FakeConfigfs::new(dtbocfg);
        let cfgfs = fs.dir.path().join("config");
        let dtbo = fs.dir.path().join("harrier.dtbo");
        std::fs::write(&dtbo, [0xD0, 0x0D, 0xFE, 0xED, 0, 0, 0, 8]).unwrap();
        // No configfs: a clear error naming both kernel interfaces.
        let e = fpga::apply_overlay_in(&cfg, &cfgfs, "harrier", &dtbo).unwrap_err();
        let s = e.to_string();
        assert!(
            s.contains("CONFIG_OF_CONFIGFS") && s.contains("dtbocfg"),
            "{s}"
        );
        std::fs::create_dir_all(cfgfs.join("device-tree/overlays")).unwrap();
        fpga::apply_overlay_in(&cfg, &cfgfs, "harrier", &dtbo).unwrap();
        let dir = cfgfs.join("device-tree/overlays/harrier");
        assert_eq!(
            std::fs::read(dir.join("dtbo")).unwrap(),
            std::fs::read(&dtbo).unwrap()
        );
        assert_eq!(cfg.applied_count(), 1);
        // A used directory is never written again (the kernel would refuse the dtbo).
        match fpga::apply_overlay_in(&cfg, &cfgfs, "harrier", &dtbo) {
            Err(e @ DriverError::Overlay { .. }) => {
                assert!(e.to_string().contains("remove it first"), "{e}")
            }
            other => panic!("{other:?}"),
        }
        assert!(fpga::remove_overlay_in(&cfg, &cfgfs, "harrier").unwrap());
        assert_eq!(cfg.applied_count(), 0);
        assert!(!fpga::remove_overlay_in(&cfg, &cfgfs, "harrier").unwrap());
        std::fs::write(fs.dir.path().join("x.dtbo"), b"nope").unwrap();
        assert!(
            fpga::apply_overlay_in(&cfg, &cfgfs, "harrier", &fs.dir.path().join("x.dtbo")).is_err()
        );
    }
}

#[test]
fn load_twice_removes_the_old_overlay_and_refuses_under_an_open_core() {
    let m = Manifest::model(2);
    for dtbocfg in [false, true] {
        let fs = FakeSys::new();
        fs.add_manifest(&m);
        let cfg = FakeConfigfs::new(dtbocfg);
        let cfgfs = fs.dir.path().join("config");
        std::fs::create_dir_all(cfgfs.join("device-tree/overlays")).unwrap();
        let dtbo = fs.dir.path().join("harrier.dtbo");
        std::fs::write(&dtbo, [0xD0, 0x0D, 0xFE, 0xED, 0, 0, 0, 8]).unwrap();
        let (bit, _) = fake_bit("7z020clg400");
        let bit_path = fs.dir.path().join("harrier_z7020.bit");
        std::fs::write(&bit_path, &bit).unwrap();
        let plan = fpga::OverlayPlan {
            configfs: cfgfs.clone(),
            name: "harrier".into(),
            dtbo: Some(dtbo.clone()),
        };
        for _ in 0..3 {
            fpga::reload(&cfg, &paths(&fs), &fs.dev(), &plan, Some(&m), &bit_path).unwrap();
            assert_eq!(
                cfg.applied_count(),
                1,
                "one overlay, applied afresh each time"
            );
        }
        // A core holds its devices (the flock a Core takes): no reprogramming, and the
        // overlay stays.
        let p = harrier_driver::LinuxPlatform::with_roots(fs.sys(), fs.dev());
        let held = harrier_driver::Platform::open_uio(&p, "harrier-dma1").unwrap();
        let mgr = fs.sys().join("class/fpga_manager/fpga0");
        std::fs::write(mgr.join("firmware"), "untouched\n").unwrap();
        match fpga::reload(&cfg, &paths(&fs), &fs.dev(), &plan, Some(&m), &bit_path) {
            Err(e @ DriverError::Busy { .. }) => {
                assert!(e.to_string().contains("harrier-dma1"), "{e}")
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(read(mgr.join("firmware")), "untouched");
        assert_eq!(cfg.applied_count(), 1);
        drop(held);
        fpga::reload(&cfg, &paths(&fs), &fs.dev(), &plan, None, &bit_path).unwrap();
    }
}

#[test]
fn bit_header_is_parsed_and_words_swapped() {
    let (bit, data) = fake_bit("7z020clg400");
    let (h, d) = fpga::parse_bit(&bit).unwrap();
    assert_eq!(h.part, "7z020clg400");
    assert_eq!(h.design, "harrier_top;UserID=0XFFFFFFFF");
    assert_eq!(h.data_len, data.len());
    assert_eq!(d, &data[..]);
    let bin = fpga::bit_to_bin(d).unwrap();
    assert_eq!(&bin[16..20], &[0x66, 0x55, 0x99, 0xAA]);
    assert_eq!(
        fpga::bit_to_bin(&bin).unwrap(),
        data,
        "swapping twice is the identity"
    );
}

#[test]
fn truncated_and_foreign_files_are_refused() {
    let (bit, _) = fake_bit("7z020clg400");
    assert!(fpga::parse_bit(&bit[..bit.len() - 3])
        .unwrap_err()
        .contains("claims"));
    assert!(fpga::parse_bit(&bit[..20]).is_err());
    assert!(fpga::parse_bit(b"\x00\x09hello world").is_err());
    assert!(fpga::bit_to_bin(&[1, 2, 3]).is_err());
}

#[test]
fn the_sync_word_must_be_where_the_kernel_looks() {
    // zynq-fpga.c reads the first 128 bytes (initial_header_size) and steps by words.
    let fs = FakeSys::new();
    fs.add_fpga_manager("operating");
    let swapped = [0x66, 0x55, 0x99, 0xAA];
    for (at, ok) in [
        (16usize, true),
        (124, true),
        (128, false),
        (200, false),
        (18, false),
    ] {
        let mut bin = vec![0xFFu8; 512];
        bin[at..at + 4].copy_from_slice(&swapped);
        let p = fs.dir.path().join(format!("s{at}.bin"));
        std::fs::write(&p, &bin).unwrap();
        let r = fpga::load(&paths(&fs), &p);
        assert_eq!(r.is_ok(), ok, "sync word at {at}: {r:?}");
        if !ok {
            assert!(r.unwrap_err().to_string().contains("128 bytes"));
        }
    }
}

#[test]
fn on_mainline_the_overlay_programs_the_pl_from_the_firmware_it_names() {
    // A mainline FPGA manager has no `firmware` attribute: `harrier load` puts the bitstream
    // where the overlay's FPGA-region fragment looks and applies the overlay.
    let m = Manifest::model(1);
    let fs = FakeSys::new();
    fs.add_manifest(&m);
    let mgr = fs.sys().join("class/fpga_manager/fpga0");
    std::fs::remove_file(mgr.join("firmware")).unwrap();
    std::fs::remove_file(mgr.join("flags")).unwrap();
    let cfg = FakeConfigfs::new(true);
    let cfgfs = fs.dir.path().join("config");
    std::fs::create_dir_all(cfgfs.join("device-tree/overlays")).unwrap();
    let dtbo = fs.dir.path().join("harrier.dtbo");
    std::fs::write(&dtbo, fake_dtbo(true)).unwrap();
    let (bit, data) = fake_bit("7z020clg400");
    let bit_path = fs.dir.path().join("harrier_z7020.bit");
    std::fs::write(&bit_path, &bit).unwrap();
    let mut plan = fpga::OverlayPlan {
        configfs: cfgfs.clone(),
        name: "harrier".into(),
        dtbo: None,
    };
    match fpga::reload(&cfg, &paths(&fs), &fs.dev(), &plan, Some(&m), &bit_path) {
        Err(e) => assert!(e.to_string().contains("--overlay"), "{e}"),
        Ok(r) => panic!("loaded without an overlay on mainline: {r:?}"),
    }
    plan.dtbo = Some(dtbo);
    let r = fpga::reload(&cfg, &paths(&fs), &fs.dev(), &plan, Some(&m), &bit_path).unwrap();
    assert_eq!(r.firmware, fs.firmware().join(fpga::OVERLAY_FIRMWARE));
    assert_eq!(
        std::fs::read(&r.firmware).unwrap(),
        fpga::bit_to_bin(&data).unwrap()
    );
    assert_eq!(cfg.applied_count(), 1);
    assert!(
        !mgr.join("firmware").exists(),
        "no linux-xlnx attribute was made up"
    );
    // A region that could not program the PL leaves the manager short of `operating`.
    std::fs::write(mgr.join("state"), "write init error\n").unwrap();
    match fpga::reload(&cfg, &paths(&fs), &fs.dev(), &plan, Some(&m), &bit_path) {
        Err(e @ DriverError::FpgaState { .. }) => assert!(e.to_string().contains("error"), "{e}"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn the_overlay_names_the_firmware_the_driver_writes() {
    let dtso = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../bitstreams/harrier-overlay.dtso"),
    )
    .unwrap();
    let want = format!("firmware-name = \"{}\";", fpga::OVERLAY_FIRMWARE);
    assert!(dtso.contains(&want), "harrier-overlay.dtso lacks {want}");
}

#[test]
fn the_pl_is_programmed_once_on_both_kernels() {
    // linux-xlnx (the manager has `firmware`) and mainline (it has not), each with the
    // shipped overlay (an FPGA-region fragment) and with one that has none.
    let m = Manifest::model(1);
    let (bit, data) = fake_bit("7z020clg400");
    for xlnx in [true, false] {
        for region in [true, false] {
            let fs = FakeSys::new();
            fs.add_manifest(&m);
            let mgr = fs.sys().join("class/fpga_manager/fpga0");
            if xlnx {
                std::fs::write(mgr.join("firmware"), "untouched\n").unwrap();
            } else {
                std::fs::remove_file(mgr.join("firmware")).unwrap();
                std::fs::remove_file(mgr.join("flags")).unwrap();
            }
            let cfg = FakeConfigfs::new(!xlnx);
            let cfgfs = fs.dir.path().join("config");
            std::fs::create_dir_all(cfgfs.join("device-tree/overlays")).unwrap();
            let dtbo = fs.dir.path().join("harrier.dtbo");
            std::fs::write(&dtbo, fake_dtbo(region)).unwrap();
            let bit_path = fs.dir.path().join("harrier_z7020.bit");
            std::fs::write(&bit_path, &bit).unwrap();
            let plan = fpga::OverlayPlan {
                configfs: cfgfs,
                name: "harrier".into(),
                dtbo: Some(dtbo),
            };
            let what = format!("xlnx {xlnx}, region {region}");
            let r = fpga::reload(&cfg, &paths(&fs), &fs.dev(), &plan, Some(&m), &bit_path);
            let firmware_attr = std::fs::read_to_string(mgr.join("firmware")).ok();
            let written: Vec<String> = std::fs::read_dir(fs.firmware())
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect();
            match (xlnx, region) {
                (_, true) => {
                    // The region alone: the file it names, and no `firmware` write.
                    let r = r.unwrap_or_else(|e| panic!("{what}: {e}"));
                    assert_eq!(
                        r.firmware,
                        fs.firmware().join(fpga::OVERLAY_FIRMWARE),
                        "{what}"
                    );
                    assert_eq!(written, [fpga::OVERLAY_FIRMWARE], "{what}");
                    assert_eq!(
                        std::fs::read(&r.firmware).unwrap(),
                        fpga::bit_to_bin(&data).unwrap()
                    );
                    if xlnx {
                        assert_eq!(
                            firmware_attr.as_deref(),
                            Some("untouched\n"),
                            "{what}: programmed twice"
                        );
                    }
                    assert_eq!(cfg.applied_count(), 1, "{what}");
                }
                (true, false) => {
                    // The manager alone, the overlay after it.
                    r.unwrap_or_else(|e| panic!("{what}: {e}"));
                    assert_eq!(
                        firmware_attr.as_deref(),
                        Some("harrier_z7020.bin"),
                        "{what}"
                    );
                    assert_eq!(written, ["harrier_z7020.bin"], "{what}");
                    assert_eq!(cfg.applied_count(), 1, "{what}");
                }
                (false, false) => {
                    let e = r.expect_err(&what).to_string();
                    assert!(e.contains("no FPGA-region fragment"), "{what}: {e}");
                    assert!(written.is_empty(), "{what}: {written:?}");
                    assert_eq!(cfg.applied_count(), 0, "{what}");
                }
            }
        }
    }
}

#[test]
fn the_shipped_overlay_has_the_region_fragment_the_boot_overlay_not() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../bitstreams");
    let text = |f: &str| std::fs::read_to_string(dir.join(f)).unwrap();
    assert!(text("harrier-overlay.dtso").contains("firmware-name"));
    assert!(!text("harrier-boot-overlay.dtso").contains("firmware-name"));
}
