//! The shipped Zenoh configuration files load.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

#[test]
fn the_shipped_zenoh_configurations_parse() {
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
