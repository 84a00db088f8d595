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

/// The TCP ports process `pid` listens on (its sockets in LISTEN state, from /proc/net/tcp
/// and tcp6).
#[allow(dead_code)]
pub fn listening_ports(pid: u32) -> Vec<u16> {
    let mut inodes = std::collections::HashSet::new();
    for e in std::fs::read_dir(format!("/proc/{pid}/fd"))
        .into_iter()
        .flatten()
        .flatten()
    {
        if let Ok(target) = std::fs::read_link(e.path()) {
            let t = target.to_string_lossy();
            if let Some(inode) = t.strip_prefix("socket:[").and_then(|s| s.strip_suffix(']')) {
                inodes.insert(inode.to_string());
            }
        }
    }
    let mut ports = Vec::new();
    for table in ["/proc/net/tcp", "/proc/net/tcp6"] {
        let Ok(text) = std::fs::read_to_string(table) else {
            continue;
        };
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split_whitespace().collect();
            // sl local_address rem_address st tx:rx tr:when retrnsmt uid timeout inode
            if f.len() > 9 && f[3] == "0A" && inodes.contains(f[9]) {
                if let Some(port) = f[1]
                    .rsplit_once(':')
                    .and_then(|(_, p)| u16::from_str_radix(p, 16).ok())
                {
                    ports.push(port);
                }
            }
        }
    }
    ports.sort_unstable();
    ports.dedup();
    ports
}
