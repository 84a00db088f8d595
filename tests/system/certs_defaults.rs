//! The defaults work together: `auvms certs --out DIR` makes every certificate that
//! `auvms up --secure DIR` needs for the system it starts by default (the simulator, the
//! planner, the recorder, `up`'s own router session and the default predictor), so that the
//! two commands as a new user types them run.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;
use std::path::Path;
use std::time::Duration;

fn path(p: &Path) -> &str {
    p.to_str().expect("a UTF-8 temporary path")
}

#[test]
fn certs_with_its_defaults_then_a_secure_up_with_its_defaults_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("certs");
    let out = common::auvms(&["certs", "--out", path(&dir)]);
    assert!(out.status.success(), "certs: {}", common::stderr(&out));

    // `up` with no --predictor and no --no-record: the default system. Only what keeps the
    // test hermetic is given: a free port, its own robot id, the recording and the summary
    // in the temporary directory, a short deterministic run.
    let endpoint = format!("tls/127.0.0.1:{}", common::free_port());
    let json = tmp.path().join("up.json");
    let rec = tmp.path().join("up.mcap");
    let m = common::Up::listening("certs-defaults", &endpoint)
        .args(&["--secure", path(&dir)])
        .lockstep()
        .duration(2)
        .record(&rec)
        .json(&json)
        .run_within(
            Duration::from_secs(120),
            "up --secure with the certificates `certs` makes by default",
        );
    assert_eq!(m["steps"], 20, "the 2 s run, metrics from 1 s on: {m}");
    assert!(
        m["fresh_ticks"].as_u64().is_some_and(|n| n > 0),
        "planned on the default predictor's forecasts: {m}"
    );
    assert_eq!(m["fallback_ticks"], 0, "{m}");
}
