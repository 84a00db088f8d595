//! `auvms certs` as a user runs it: the CA and every component's certificate, keys mode 0600,
//! certificates an independent verifier (openssl) accepts, a later `--add` into the same
//! directory without touching what is there, no key ever overwritten, a loose CA key refused.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;

use std::os::unix::fs::PermissionsExt;
use std::path::Path;

fn openssl(args: &[&str]) -> std::process::Output {
    std::process::Command::new("openssl")
        .args(args)
        .output()
        .expect("openssl (installed by .ci/run)")
}

fn verify(dir: &Path, name: &str) {
    let ca = dir.join("ca.pem");
    let cert = dir.join(format!("{name}.pem"));
    let out = openssl(&[
        "verify",
        "-CAfile",
        ca.to_str().unwrap(),
        cert.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{name}: {}", common::stderr(&out));
}

fn subject_and_sans(dir: &Path, name: &str) -> String {
    let cert = dir.join(format!("{name}.pem"));
    let out = openssl(&[
        "x509",
        "-in",
        cert.to_str().unwrap(),
        "-noout",
        "-subject",
        "-ext",
        "subjectAltName",
    ]);
    assert!(out.status.success(), "{}", common::stderr(&out));
    common::stdout(&out)
}

fn mode(path: &Path) -> u32 {
    std::fs::metadata(path).unwrap().permissions().mode() & 0o777
}

#[test]
fn certs_makes_a_ca_and_every_component_and_adds_predictors_later() {
    let _any = common::parallel();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("certs");
    let d = dir.to_str().unwrap();
    let out = common::auvms_ok(&[
        "certs",
        "--out",
        d,
        "--host",
        "topside.local",
        "--host",
        "localhost",
        "--host",
        "topside.local",
        "--add",
        "predictor:ar2",
    ]);
    let names = [
        "vehicle-sim",
        "planner",
        "recorder",
        "router",
        "operator",
        "viewer",
        "predictor-ar2",
    ];
    for name in names {
        verify(&dir, name);
        assert_eq!(mode(&dir.join(format!("{name}.key"))), 0o600, "{name}.key");
        let text = subject_and_sans(&dir, name);
        assert!(text.contains(&format!("CN = {name}")), "{text}");
        for san in ["DNS:localhost", "IP Address:127.0.0.1", "DNS:topside.local"] {
            // Each name once, however often --host gives it.
            assert_eq!(text.matches(san).count(), 1, "{name}: {san} in {text}");
        }
        assert!(
            common::stdout(&out).contains(&format!("{name}.key")),
            "printed"
        );
    }
    assert_eq!(mode(&dir.join("ca.key")), 0o600);
    let before: Vec<Vec<u8>> = names
        .iter()
        .map(|n| std::fs::read(dir.join(format!("{n}.key"))).unwrap())
        .collect();

    // Later, into the same directory: only the new one, signed by the same CA.
    common::auvms_ok(&["certs", "--out", d, "--add", "predictor:ar3"]);
    verify(&dir, "predictor-ar3");
    let after: Vec<Vec<u8>> = names
        .iter()
        .map(|n| std::fs::read(dir.join(format!("{n}.key"))).unwrap())
        .collect();
    assert_eq!(before, after, "nothing there was touched");

    // Never an existing key.
    let out = common::auvms(&["certs", "--out", d, "--add", "predictor:ar3"]);
    common::assert_fails_saying(&out, &["refusing to overwrite", "predictor-ar3.key"]);

    // Bad input: another role, a bad id, a CA key others may read.
    for (args, says) in [
        (vec!["--add", "planner:x"], "only predictor:<id>"),
        (vec!["--add", "predictor:a b"], "predictor id"),
    ] {
        let mut all = vec!["certs", "--out", d];
        all.extend(args);
        let out = common::auvms(&all);
        common::assert_fails_saying(&out, &[says]);
    }
    std::fs::set_permissions(dir.join("ca.key"), std::fs::Permissions::from_mode(0o644)).unwrap();
    let out = common::auvms(&["certs", "--out", d, "--add", "predictor:ar4"]);
    common::assert_fails_saying(&out, &["ca.key", "chmod 600"]);

    // A directory with a component's key but no CA: refused before anything is written, so
    // no new CA ends up beside the old key.
    let half = tmp.path().join("half");
    std::fs::create_dir_all(&half).unwrap();
    std::fs::write(half.join("planner.key"), "old").unwrap();
    let out = common::auvms(&["certs", "--out", half.to_str().unwrap()]);
    common::assert_fails_saying(&out, &["refusing to overwrite", "planner.key"]);
    let left: Vec<_> = std::fs::read_dir(&half)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        left,
        ["planner.key"],
        "certs wrote into a refused directory"
    );
}
