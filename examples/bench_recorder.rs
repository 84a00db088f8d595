//! Recorder throughput over loopback: this process floods small messages (an `ArmCommand`,
//! about 170 bytes of JSON) on one key as fast as Zenoh takes them, into a real `auvms record`
//! process; then the recording is read back and every message is counted. Reports the
//! recorder's receive rate (messages over the span of their receive times) and drops.
//!
//! `cargo build --release && cargo run --release --example bench_recorder -- [COUNT [RATE]]`
//! (COUNT defaults to 500,000; RATE, messages per second, paces the flood; 0 or none: as
//! fast as Zenoh takes them).

#![allow(clippy::expect_used, clippy::unwrap_used)]

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use protocol::{encode, ArmCommand, Header, Keys, SCHEMA_VERSION};
use zenoh::qos::CongestionControl;

fn main() -> anyhow::Result<()> {
    let count: u64 = std::env::args()
        .nth(1)
        .map(|s| s.replace(['_', ','], "").parse())
        .transpose()?
        .unwrap_or(500_000);
    let rate: f64 = std::env::args()
        .nth(2)
        .map(|s| s.replace(['_', ','], "").parse())
        .transpose()?
        .unwrap_or(0.0);
    let exe = std::env::current_exe()?
        .parent()
        .and_then(|p| p.parent())
        .map(|p| p.join("auvms"))
        .filter(|p| p.exists())
        .ok_or_else(|| anyhow::anyhow!("build the auvms binary first: cargo build --release"))?;
    let dir = tempfile::tempdir()?;
    let out = dir.path().join("bench.mcap");
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()?;
    let keys = Keys::new("bench").map_err(anyhow::Error::msg)?;
    let mut cfg = zenoh::Config::default();
    cfg.insert_json5("scouting/multicast/enabled", "false")
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    cfg.insert_json5("listen/endpoints", &format!("[\"{endpoint}\"]"))
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let session = rt
        .block_on(async { zenoh::open(cfg).await })
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut recorder = Command::new(&exe)
        .args(["record", "--robot", "bench", "--connect", &endpoint])
        .arg("--out")
        .arg(&out)
        .stderr(Stdio::piped())
        .spawn()?;
    // Wait for the recorder's liveliness token.
    let alive = rt.block_on(async {
        let until = Instant::now() + Duration::from_secs(30);
        while Instant::now() < until {
            let replies = session
                .liveliness()
                .get(keys.alive_of("recorder", "*"))
                .await
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            if replies.recv_async().await.is_ok() {
                return anyhow::Ok(true);
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        Ok(false)
    })?;
    anyhow::ensure!(alive, "the recorder did not come up in 30 s");
    let key = keys.arm_command();
    let started = Instant::now();
    rt.block_on(async {
        let publisher = session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Block)
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        tokio::time::sleep(Duration::from_millis(300)).await;
        let t0 = Instant::now();
        for k in 0..count {
            if rate > 0.0 {
                // Paced: never ahead of k / rate seconds.
                while t0.elapsed().as_secs_f64() * rate < k as f64 {
                    tokio::time::sleep(Duration::from_micros(200)).await;
                }
            }
            let msg = ArmCommand {
                header: Header {
                    schema: SCHEMA_VERSION,
                    k,
                    stamp_ns: k * 1000,
                    source: "bench".into(),
                    incarnation: 1,
                    seq: k,
                },
                qdot_rad_s: [0.001 * (k % 100) as f64; 6],
            };
            publisher
                .put(encode(&msg))
                .await
                .map_err(|e| anyhow::anyhow!("{e}"))?;
        }
        anyhow::Ok(())
    })?;
    let publish_secs = started.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_secs(2));
    Command::new("kill")
        .args(["-INT", &recorder.id().to_string()])
        .status()?;
    let status = recorder.wait()?;
    let mut stderr = String::new();
    if let Some(mut e) = recorder.stderr.take() {
        std::io::Read::read_to_string(&mut e, &mut stderr)?;
    }
    anyhow::ensure!(status.success(), "recorder failed: {stderr}");
    let bytes = std::fs::read(&out)?;
    let rec = recorder::read_recording("bench.mcap", &bytes)?;
    let got: Vec<&recorder::RecordedMessage> =
        rec.messages.iter().filter(|m| m.topic == key).collect();
    let first = got.iter().map(|m| m.log_time_ns).min().unwrap_or(0);
    let last = got.iter().map(|m| m.log_time_ns).max().unwrap_or(0);
    let span_secs = (last - first) as f64 * 1e-9;
    println!("| offered msg/s | published | recorded | dropped | publish s | receive span s | recorded msg/s | file MB |");
    println!("|---|---|---|---|---|---|---|---|");
    println!(
        "| {} | {count} | {} | {} | {publish_secs:.2} | {span_secs:.2} | {:.0} | {:.1} |",
        if rate > 0.0 {
            format!("{rate:.0}")
        } else {
            "max".into()
        },
        got.len(),
        count - got.len() as u64,
        got.len() as f64 / span_secs.max(1e-9),
        bytes.len() as f64 / 1e6
    );
    eprintln!("recorder: {}", stderr.trim());
    rt.block_on(async { session.close().await })
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}
