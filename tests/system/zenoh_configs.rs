//! The shipped Zenoh configuration files load.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;

#[test]
fn the_shipped_zenoh_configurations_parse() {
    let _any = common::parallel();
    for name in ["onboard.json5", "topside.json5"] {
        let path = common::workspace_root().join("configs/zenoh").join(name);
        let cfg = zenoh::Config::from_file(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        let mode = cfg.get_json("mode").expect("mode");
        assert!(
            mode.contains("peer") || mode.contains("client"),
            "{name}: {mode}"
        );
    }
}

/// The lines that are not comments.
fn content(text: &str) -> String {
    text.lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn the_secure_router_configuration_is_the_generators() {
    let _any = common::parallel();
    let tmp = tempfile::tempdir().unwrap();
    let certs = tmp.path().join("certs");
    let d = certs.to_str().unwrap();
    common::auvms_ok(&[
        "certs",
        "--out",
        d,
        "--host",
        "10.0.0.2",
        "--add",
        "predictor:ar2",
        "--add",
        "predictor:topside",
    ]);
    let out = common::auvms_ok(&["acl", "--router", "--certs", d]);
    let generated = common::stdout(&out).replace(d, "/etc/auvms/certs");
    let path = common::workspace_root().join("configs/zenoh/secure/router.json5");
    let shipped = std::fs::read_to_string(&path).unwrap();
    assert!(
        content(&shipped) == content(&generated),
        "configs/zenoh/secure/router.json5 is not what `auvms acl --router` makes: regenerate \
         it (see its first lines)"
    );
    let cfg = zenoh::Config::from_file(&path).unwrap();
    assert!(cfg.get_json("mode").unwrap().contains("router"));
    assert!(cfg
        .get_json("access_control/default_permission")
        .unwrap()
        .contains("deny"));
}

fn secure_args(file: &str, dir: &std::path::Path, cert: &str) -> node_kit::CommonArgs {
    node_kit::CommonArgs {
        robot: "spir".into(),
        connect: Vec::new(),
        listen: Vec::new(),
        mode: node_kit::Mode::Peer,
        zenoh_config: Some(common::workspace_root().join("configs/zenoh").join(file)),
        secure: Some(dir.to_path_buf()),
        cert: Some(cert.into()),
        default_cert: None,
    }
}

#[test]
fn the_secure_host_configurations_take_certificates_and_the_insecure_ones_are_refused() {
    let _any = common::parallel();
    let tmp = tempfile::tempdir().unwrap();
    let certs = tmp.path().join("certs");
    common::auvms_ok(&["certs", "--out", certs.to_str().unwrap()]);
    for (file, cert) in [
        ("secure/onboard.json5", "planner"),
        ("secure/topside.json5", "operator"),
    ] {
        let mut a = secure_args(file, &certs, cert);
        if file.contains("topside") {
            a.mode = node_kit::Mode::Client;
        }
        let cfg = a
            .zenoh_config()
            .unwrap_or_else(|e| panic!("{file} with --secure: {e:#}"));
        let protocols = cfg.get_json("transport/link/protocols").unwrap();
        assert!(
            protocols.contains("tls") && !protocols.contains("tcp"),
            "{protocols}"
        );
        let acl = cfg.get_json("access_control/enabled").unwrap();
        assert!(acl.contains("true"), "{file}: {acl}");
    }
    // The insecure onboard file listens on tcp/: refused under --secure, naming the file.
    let e = secure_args("onboard.json5", &certs, "planner")
        .zenoh_config()
        .unwrap_err();
    let text = format!("{e:#}");
    assert!(
        text.contains("onboard.json5") && text.contains("tcp/127.0.0.1:7447"),
        "{text}"
    );
}
