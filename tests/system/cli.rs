//! The command line end to end: real processes, real files. Bad input gets a clear error that
//! names the file and line (or the field) and a non-zero exit, never a panic.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;
use crate::viewer;

use std::fs;
use std::path::Path;

use common::{auvms, stderr, stdout};

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    fs::write(&p, text).expect("write");
    p.display().to_string()
}

/// A valid motion file of `rows` samples at 20 Hz.
fn motion(rows: usize) -> String {
    let mut s = String::from("t,u,v,w,p,q,r\n");
    for k in 0..rows {
        let t = k as f64 * 0.05;
        let w = (t * 2.5).sin() * 0.05;
        s += &format!(
            "{t:.3},{:.5},0.001,{w:.5},0.002,{:.5},0.0\n",
            w * 0.5,
            w * 0.3
        );
    }
    s
}

fn assert_fails(args: &[&str], needles: &[&str]) {
    let o = auvms(args);
    let err = stderr(&o);
    assert!(!o.status.success(), "{args:?} should fail\n{err}");
    assert!(!err.contains("panicked"), "{args:?} panicked:\n{err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: stderr lacks '{n}':\n{err}");
    }
}

#[test]
fn bad_motion_files_are_reported_with_file_and_line() {
    let _any = common::parallel();
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    let missing = write(
        d,
        "missing.csv",
        "t,u,v,w,p,q\n0,0,0,0,0,0\n0.05,0,0,0,0,0\n",
    );
    assert_fails(
        &["sweep", "--motion", &missing],
        &["missing.csv:1", "missing column 'r'"],
    );

    let mut text = motion(50);
    text = text.replacen("0.100,", "0.100,abc_", 1);
    let bad = write(d, "cell.csv", &text);
    assert_fails(
        &["sweep", "--motion", &bad],
        &["cell.csv:4", "column 'u'", "not a finite number"],
    );

    let text = motion(50).replacen("0.002,", "NaN,", 3);
    let nan = write(d, "nan.csv", &text);
    assert_fails(
        &["sweep", "--motion", &nan],
        &["nan.csv:2", "column 'p'", "'NaN'"],
    );

    let mut lines: Vec<String> = motion(50).lines().map(str::to_string).collect();
    lines.swap(10, 11);
    let unsorted = write(d, "order.csv", &(lines.join("\n") + "\n"));
    assert_fails(
        &["sweep", "--motion", &unsorted],
        &["order.csv:12", "strictly increasing"],
    );

    let short = write(d, "short.csv", &motion(40));
    assert_fails(
        &["sweep", "--motion", &short],
        &["short.csv", "60.000 s", "covers only"],
    );
    assert_fails(
        &[
            "sweep",
            "--motion",
            &short,
            "--duration",
            "2",
            "--start",
            "5",
        ],
        &["short.csv", "lower --start or --duration"],
    );
    let ragged = write(d, "ragged.csv", "t,u,v,w,p,q,r\n0,0,0,0,0,0,0\n0.05,0,0\n");
    assert_fails(
        &["sweep", "--motion", &ragged],
        &["ragged.csv:3", "3 fields"],
    );
    assert_fails(
        &["sweep", "--motion", "/nonexistent/sea.csv"],
        &["cannot open motion file /nonexistent/sea.csv"],
    );
}

#[test]
fn bad_configuration_values_name_the_field_and_range() {
    let _any = common::parallel();
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    let cfg = write(d, "bad.toml", "[mpc]\nhorizon = 0\n");
    assert_fails(
        &["sweep", "--config", &cfg],
        &["bad.toml", "mpc.horizon", "1..=200"],
    );
    let cfg = write(d, "weights.toml", "[mpc]\nw_attitude_per_deg2 = -1.0\n");
    assert_fails(
        &["sweep", "--config", &cfg],
        &["weights.toml", "mpc.w_attitude_per_deg2", ">= 0"],
    );
    let cfg = write(d, "typo.toml", "[timing]\ndt_sec = 0.05\n");
    assert_fails(&["sweep", "--config", &cfg], &["typo.toml", "dt_sec"]);
    let cfg = write(d, "syntax.toml", "[timing\n");
    assert_fails(&["sweep", "--config", &cfg], &["syntax.toml", "line 1"]);
    let cfg = write(
        d,
        "q0.toml",
        "[arm]\nq0_rad = [0.0, -1.2, 1.6, -0.4, 9.0, 0.0]\n",
    );
    assert_fails(
        &["sweep", "--config", &cfg],
        &["q0.toml", "arm.q0_rad", "joint 5"],
    );
    assert_fails(
        &["sweep", "--window", "5", "--predictors", "ar3"],
        &["--predictors ar3", "n - p >= p", "raise --window"],
    );
    let cfg = write(
        d,
        "window.toml",
        "[predictor]\nmodel = \"ar4\"\nwindow = 7\n",
    );
    assert_fails(
        &["sweep", "--config", &cfg],
        &["window.toml", "predictor.window", "at least 8"],
    );
    assert_fails(
        &["sweep", "--predictors", "ar0"],
        &["unknown predictor 'ar0'"],
    );
    assert_fails(&["sweep", "--duration=-3"], &["timing.duration_secs"]);
    // rlsP and oracle: the forgetting factor's range, and the oracle only offline.
    for bad in ["0", "1.5", "-0.2", "nan"] {
        let flag = format!("--forgetting={bad}");
        assert_fails(
            &["sweep", &flag, "--predictors", "rls16"],
            &["predictor.forgetting", "outside (0, 1]"],
        );
    }
    assert_fails(
        &[
            "predict",
            "--model",
            "rls8",
            "--forgetting",
            "2",
            "--input",
            "x.csv",
            "--output",
            "-",
        ],
        &["--model rls8", "outside (0, 1]"],
    );
    assert_fails(
        &["up", "--predictor", "oracle", "--no-record"],
        &["--predictor oracle", "offline", "sweep and evaluate"],
    );
    assert_fails(
        &["predictor", "--model", "oracle"],
        &["--model oracle", "offline"],
    );
    assert_fails(
        &["up", "--mode", "client", "--no-record"],
        &["--mode client needs --connect"],
    );
    assert_fails(
        &["sweep", "--seed", "18446744073709551615"],
        &["disturbance.seed", "TOML integer"],
    );
    let cfg = write(d, "oracle.toml", "[predictor]\nmodel = \"oracle\"\n");
    assert_fails(
        &["sweep", "--config", &cfg],
        &["oracle.toml", "predictor.model", "offline"],
    );
    assert_fails(
        &["sweep", "--station-keeping=-1"],
        &["station_keeping_tau_secs"],
    );
    assert_fails(
        &["sweep", "--horizons", "0"],
        &["--horizons 0", "mpc.horizon"],
    );
}

#[test]
fn sweep_json_has_exactly_the_documented_fields() {
    let _any = common::parallel();
    let dir = tempfile::tempdir().expect("tmp");
    let json = dir.path().join("r.json");
    let csv_dir = dir.path().join("series");
    let o = auvms(&[
        "sweep",
        "--duration",
        "10",
        "--horizons",
        "1,3",
        "--predictors",
        "none,last,ar2,ar3,ar4",
        "--jobs",
        "2",
        "--json",
        json.to_str().expect("utf8"),
        "--csv-dir",
        csv_dir.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(
        out.contains("| 3 | ar2 |") && out.contains("2.07"),
        "table with the paper beside:\n{out}"
    );
    let v: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(&json).expect("json")).expect("valid");
    let arr = v.as_array().expect("array");
    assert_eq!(arr.len(), 10);
    let fields = [
        "horizon",
        "predictor",
        "pos_mean_mm",
        "pos_std_mm",
        "ang_mean_deg",
        "ang_std_deg",
        "steps",
        "solve_p50_us",
        "solve_p99_us",
        "step_p50_us",
        "step_p99_us",
        "limit_violations",
        "guard_trips",
    ];
    for obj in arr {
        let obj = obj.as_object().expect("object");
        let mut keys: Vec<&str> = obj.keys().map(String::as_str).collect();
        keys.sort_unstable();
        let mut want = fields.to_vec();
        want.sort_unstable();
        assert_eq!(keys, want);
        assert_eq!(obj["steps"], 180, "t >= 1 s of 10 s");
        assert_eq!(obj["limit_violations"], 0);
    }
    assert_eq!(arr[0]["horizon"], 1);
    assert_eq!(arr[0]["predictor"], "none");
    // One CSV per run with the documented header.
    let series = fs::read_to_string(csv_dir.join("N3-ar2.csv")).expect("series");
    let header = series.lines().next().expect("header");
    assert_eq!(header, auvms::lab::sweep::SERIES_HEADER);
    assert_eq!(series.lines().count(), 1 + 200);

    // And the plots of it.
    let png_dir = dir.path().join("plots");
    let o = auvms(&[
        "plot",
        "--csv-dir",
        csv_dir.to_str().expect("utf8"),
        "--out",
        png_dir.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["fig3_forecasts.png", "fig5_position.png", "fig6_errors.png"] {
        let bytes = fs::read(png_dir.join(f)).expect("png written");
        assert_eq!(&bytes[1..4], b"PNG", "{f}");
        assert!(
            bytes.len() > 20_000,
            "{f} has content ({} bytes)",
            bytes.len()
        );
    }
    assert_fails(
        &[
            "plot",
            "--csv-dir",
            dir.path().to_str().expect("utf8"),
            "--out",
            "x",
        ],
        &["no run files"],
    );
}

#[test]
fn predict_writes_one_row_per_origin_and_step() {
    let _any = common::parallel();
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    // 1, 2, 3, 5, 8, ... : AR(2) on a window of 4 recovers a1 = a2 = 1 exactly.
    let mut fib = vec![1.0f64, 2.0];
    for k in 2..10 {
        fib.push(fib[k - 1] + fib[k - 2]);
    }
    let mut text = String::from("time,x,y\n");
    for (k, v) in fib.iter().enumerate() {
        text += &format!("{},{v},{}\n", k as f64 * 0.5, -v);
    }
    let input = write(d, "fib.csv", &text);
    let output = d.join("out.csv");
    let o = auvms(&[
        "predict",
        "--model",
        "ar2",
        "--window",
        "4",
        "--horizon",
        "2",
        "--input",
        &input,
        "--output",
        output.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = fs::read_to_string(&output).expect("out");
    let rows: Vec<Vec<f64>> = out
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|c| c.parse().expect("number")).collect())
        .collect();
    assert_eq!(out.lines().next(), Some("t,step,x,y"));
    assert_eq!(
        rows.len(),
        (10 - 3) * 2,
        "origins from the 4th sample on, 2 steps each"
    );
    // Origin t = 1.5 (4th sample, value 5): steps give 8 and 13.
    assert_eq!(rows[0][0], 1.5);
    assert_eq!(rows[0][1], 1.0);
    assert!(
        (rows[0][2] - 8.0).abs() < 1e-9 && (rows[0][3] + 8.0).abs() < 1e-9,
        "{:?}",
        rows[0]
    );
    assert!((rows[1][2] - 13.0).abs() < 1e-9, "{:?}", rows[1]);

    let uneven = write(d, "uneven.csv", "t,x\n0,1\n0.5,2\n1.2,3\n");
    assert_fails(
        &["predict", "--input", &uneven, "--output", "-"],
        &["uneven.csv:4", "uniformly spaced"],
    );
    let nan = write(d, "nan.csv", "t,x\n0,1\n0.5,nan\n");
    assert_fails(
        &["predict", "--input", &nan, "--output", "-"],
        &["nan.csv:3", "column 'x'"],
    );
    assert_fails(
        &[
            "predict", "--input", &input, "--output", "-", "--window", "3",
        ],
        &["n - p >= p"],
    );
}

#[test]
fn help_explains_every_command() {
    let _any = common::parallel();
    for cmd in ["sweep", "predict", "plot", "bench"] {
        let o = auvms(&[cmd, "--help"]);
        assert!(o.status.success());
        assert!(stdout(&o).len() > 300, "{cmd} --help explains");
    }
    let o = auvms(&["--help"]);
    assert!(stdout(&o).contains("sweep"));
}

#[test]
fn report_rejects_missing_foreign_and_corrupt_files_clearly() {
    let _any = common::parallel();
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    assert_fails(
        &["report", "/nonexistent/session.mcap"],
        &["cannot read /nonexistent/session.mcap"],
    );
    let text = write(d, "notes.mcap", "not an mcap file\n");
    assert_fails(&["report", &text], &["notes.mcap: not an MCAP file"]);
    let mut w = mcap::Writer::new(std::io::Cursor::new(Vec::new())).expect("writer");
    let ch = w
        .add_channel(0, "/camera/image", "raw", &Default::default())
        .expect("channel");
    let header = mcap::records::MessageHeader {
        channel_id: ch,
        sequence: 0,
        log_time: 1,
        publish_time: 1,
    };
    w.write_to_known_channel(&header, b"x").expect("write");
    w.finish().expect("finish");
    let foreign = d.join("other-tool.mcap");
    fs::write(&foreign, w.into_inner().into_inner()).expect("write");
    let foreign_s = foreign.to_str().expect("utf8");
    assert_fails(
        &["report", foreign_s],
        &["other-tool.mcap: an MCAP file, but not an auvms recording"],
    );
    let mut bytes = fs::read(&foreign).expect("read");
    bytes[8] = 0x33;
    fs::write(&foreign, &bytes).expect("write");
    assert_fails(&["report", foreign_s], &["corrupt at byte 8"]);
}

#[test]
fn every_schema_auvms_schema_prints_opens_in_a_viewer() {
    let _any = common::parallel();
    let o = auvms(&["schema"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(doc["schema_version"], protocol::SCHEMA_VERSION);
    let types = doc["types"].as_object().unwrap();
    assert_eq!(types.len(), protocol::MESSAGE_TYPES.len());
    for (name, schema) in types {
        let breaches = protocol::viewer_rule_violations(schema);
        assert!(breaches.is_empty(), "{name}: {breaches:#?}");
        let defs = viewer::message_definition(schema).unwrap_or_else(|e| panic!("{name}: {e}"));
        let header = defs[viewer::ROOT]
            .iter()
            .find(|f| f.name == "header")
            .expect(name);
        assert!(header.is_complex, "{name}: header is an object");
    }
}
