//! Shared helpers of the workspace tests.
#![allow(dead_code)]
#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// The workspace root (this package's manifest directory).
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A file of `../shared/data/` beside the workspace, or `None` (with the reason printed) when
/// it is absent. Under CI (CI=true) a missing file is a failure, never a skip.
pub fn shared_data(name: &str) -> Option<PathBuf> {
    let path = workspace_root()
        .parent()
        .map(|p| p.join("shared").join("data").join(name));
    match path {
        Some(p) if p.is_file() => Some(p),
        other => {
            let shown = other.map_or_else(|| "../shared/data".into(), |p| p.display().to_string());
            if std::env::var("CI").is_ok_and(|v| v == "true") {
                panic!("CI=true and the shared data file {shown} is missing");
            }
            println!("SKIP: {shown} is absent (the shared data sits beside the workspace)");
            None
        }
    }
}

/// Runs the auvms binary with `args`.
pub fn auvms(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_auvms"))
        .args(args)
        .current_dir(workspace_root())
        .output()
        .expect("the auvms binary runs")
}

/// Standard error as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Standard output as text.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Waits for `child` for at most `timeout` (then kills it and fails), returning its output.
pub fn wait_output(mut child: std::process::Child, timeout: std::time::Duration) -> Output {
    let until = std::time::Instant::now() + timeout;
    loop {
        match child.try_wait() {
            Ok(Some(_)) => break,
            Ok(None) if std::time::Instant::now() < until => {
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            _ => {
                let _ = child.kill();
                let out = child.wait_with_output().expect("output");
                panic!("timed out after {timeout:?}: {}", stderr(&out));
            }
        }
    }
    child.wait_with_output().expect("output")
}
