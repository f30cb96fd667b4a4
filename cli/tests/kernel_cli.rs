//! `harrier kernel` through the binary: the SVD errors of kernels that are and are not
//! separable, text and JSON input (file and stdin), the JSON contract, and one-line errors
//! (exit 1) for bad kernels.

use std::io::Write;
use std::process::{Command, Output, Stdio};

fn harrier(args: &[&str], stdin: Option<&str>) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_harrier"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run harrier");
    let mut pipe = child.stdin.take().unwrap();
    // harrier may stop reading early (an oversized input): a broken pipe is expected
    let _ = pipe.write_all(stdin.unwrap_or("").as_bytes());
    drop(pipe);
    child.wait_with_output().expect("harrier output")
}

/// A 7x7 zero-sum Laplacian of Gaussian (sigma 1.2), computed here, as text rows.
fn log7() -> String {
    let mut rows = vec![vec![0.0f64; 7]; 7];
    for (y, row) in rows.iter_mut().enumerate() {
        for (x, v) in row.iter_mut().enumerate() {
            let (dx, dy) = (x as f64 - 3.0, y as f64 - 3.0);
            let q = (dx * dx + dy * dy) / (2.0 * 1.2 * 1.2);
            *v = (1.0 - q) * (-q).exp();
        }
    }
    let mean = rows.iter().flatten().sum::<f64>() / 49.0;
    rows.iter()
        .map(|r| {
            r.iter()
                .map(|v| format!("{:.9}", v - mean))
                .collect::<Vec<_>>()
                .join(" ")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn json(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

#[test]
fn a_laplacian_of_gaussian_needs_three_terms() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("log7.txt");
    std::fs::write(&path, format!("# LoG 7x7\n{}\n", log7())).unwrap();
    let doc = json(&harrier(
        &["kernel", path.to_str().unwrap(), "--json"],
        None,
    ));
    assert_eq!(doc["n"], 7);
    assert_eq!(doc["tw"], 12);
    let ranks = doc["ranks"].as_array().unwrap();
    assert_eq!(ranks.len(), 7);
    let err = |r: usize| ranks[r - 1]["error"].as_f64().unwrap();
    let svd = |r: usize| ranks[r - 1]["svd_error"].as_f64().unwrap();
    // not separable: rank 1 and 2 leave a visible error, rank 3 only quantisation's
    assert!(svd(1) > 0.05 && svd(2) > 1e-3, "{} {}", svd(1), svd(2));
    assert!(svd(3) < 1e-6, "{}", svd(3));
    assert!(err(3) < 2e-3 && err(3) >= svd(3), "{}", err(3));
    for q in ranks {
        let r = q["rank"].as_u64().unwrap() as usize;
        for side in ["u", "v"] {
            let taps = q[side].as_array().unwrap();
            assert_eq!(taps.len(), r);
            for t in taps {
                let t = t.as_array().unwrap();
                assert_eq!(t.len(), 7);
                assert!(t.iter().all(|x| x.as_i64().unwrap().abs() <= 2047));
            }
        }
    }
    // the text form prints the same errors, and the taps of one rank as Verilog
    let out = harrier(&["kernel", path.to_str().unwrap(), "--rank", "3"], None);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("kernel 7x7"), "{text}");
    assert!(text.contains(&format!("{:.6e}", err(3))), "{text}");
    assert!(
        text.contains("conv_factored #(.N(7), .RANK(3), .TW(12), .U(252'b"),
        "{text}"
    );
    // beyond conv_factored's RANK bound: the taps, but no instantiation
    let out = harrier(&["kernel", path.to_str().unwrap(), "--rank", "5"], None);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("U4 = [") && !text.contains("conv_factored #("),
        "{text}"
    );
    assert!(text.contains("conv_factored takes RANK 1..=4"), "{text}");
}

#[test]
fn a_separable_kernel_is_one_term_and_json_comes_on_stdin() {
    let doc = json(&harrier(
        &["kernel", "-", "--json", "--tw", "10"],
        Some("[[1, 2, 1], [2, 4, 2], [1, 2, 1]]"),
    ));
    let r1 = &doc["ranks"][0];
    assert_eq!(r1["error"].as_f64().unwrap(), 0.0);
    // [1 2 1] (x) [1 2 1] in 10-bit taps: powers of two times the binomial
    let u: Vec<i64> = r1["u"][0]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_i64().unwrap())
        .collect();
    assert_eq!(u[1], 2 * u[0]);
    assert_eq!(u[0], u[2]);
    assert!(u[1] <= 511 && u[1] > 255);
}

#[test]
fn bad_kernels_are_one_line_errors_with_exit_1() {
    let cases: &[(&str, &str)] = &[
        ("1 2\n3 4\n", "odd side"),
        ("1 2 3\n4 5\n6 7 8\n", "not square"),
        ("1 2 3\n4 x 6\n7 8 9\n", "line 2: 'x' is not a number"),
        ("", "empty input"),
        ("0 0 0\n0 0 0\n0 0 0\n", "all zero"),
        ("[[1, 2, 3], [4, 5]", "not a JSON array"),
        ("1 2 3\n4 NaN 6\n7 8 9\n", "not a finite number"),
    ];
    for (input, want) in cases {
        let out = harrier(&["kernel", "-"], Some(input));
        assert_eq!(out.status.code(), Some(1), "{input:?}");
        let err = String::from_utf8(out.stderr).unwrap();
        assert!(
            err.starts_with("harrier: error:") && err.contains(want),
            "{input:?}: {err}"
        );
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(out.stdout.is_empty());
    }
    let out = harrier(&["kernel", "/nonexistent/kernel.txt"], None);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot open /nonexistent/kernel.txt"));
    let out = harrier(
        &["kernel", "-", "--rank", "4"],
        Some("1 2 1\n2 4 2\n1 2 1\n"),
    );
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--rank 4 is outside 1..=3"));
    let big = "1 ".repeat(600_000);
    let out = harrier(&["kernel", "-"], Some(&big));
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("larger than"));
    // a tap width conv_factored does not take is a usage error
    let out = harrier(
        &["kernel", "-", "--tw", "19"],
        Some("1 2 1\n2 4 2\n1 2 1\n"),
    );
    assert_eq!(out.status.code(), Some(2));
}
