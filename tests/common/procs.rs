//! The processes of a running `up`: its children by subcommand, found in /proc.

use std::time::{Duration, Instant};

/// The auvms subcommand of process `pid` (its argv[1]).
pub fn subcommand_of(pid: u32) -> Option<String> {
    let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
    let arg = cmdline.split(|b| *b == 0).nth(1)?;
    Some(String::from_utf8_lossy(arg).into_owned())
}

/// The children of `pid` running `auvms <subcommand>`.
pub fn children_running(pid: u32, subcommand: &str) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(p) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{p}/stat")) else {
            continue;
        };
        let Some((_, rest)) = stat.rsplit_once(')') else {
            continue;
        };
        let fields: Vec<&str> = rest.split_whitespace().collect();
        let zombie = fields.first() == Some(&"Z");
        if !zombie
            && fields.get(1).and_then(|f| f.parse::<u32>().ok()) == Some(pid)
            && subcommand_of(p).as_deref() == Some(subcommand)
        {
            out.push(p);
        }
    }
    out
}

/// Waits (at most `timeout`) for a child of `pid` running `subcommand`.
pub fn wait_child(pid: u32, subcommand: &str, timeout: Duration) -> u32 {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(p) = children_running(pid, subcommand).first() {
            return *p;
        }
        assert!(
            Instant::now() < deadline,
            "no {subcommand} child of up within {timeout:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}
