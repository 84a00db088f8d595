//! The recording core's own speed, without the network: small messages written to memory.
//! `cargo run --release -p recorder --example record_core`

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::io::Cursor;
use std::time::Instant;

use protocol::{encode, ArmCommand, Header, Keys, SCHEMA_VERSION};
use recorder::{Recorder, RecorderOptions};

fn main() {
    let keys = Keys::new("bench").unwrap();
    let key = keys.arm_command();
    let n = 500_000u64;
    let payloads: Vec<Vec<u8>> = (0..n)
        .map(|k| {
            encode(&ArmCommand {
                header: Header {
                    schema: SCHEMA_VERSION,
                    k,
                    stamp_ns: k * 1000,
                    source: "bench".into(),
                    incarnation: 1,
                    seq: k,
                },
                qdot_rad_s: [0.001 * (k % 100) as f64; 6],
            })
        })
        .collect();
    let mut rec = Recorder::new(Cursor::new(Vec::new()), RecorderOptions::default()).unwrap();
    let t = Instant::now();
    for (k, p) in payloads.iter().enumerate() {
        rec.record(&key, p, k as u64 * 2_000).unwrap();
    }
    let (stats, _) = rec.finish().unwrap();
    let secs = t.elapsed().as_secs_f64();
    println!(
        "{} messages in {secs:.3} s: {:.0} msg/s, {:.2} us each",
        stats.messages,
        stats.messages as f64 / secs,
        secs * 1e6 / stats.messages as f64
    );
}
