//! `auvms play` against real processes: a recording sent again selected, windowed, remapped
//! and looped, and a recorded sea played into a new predictor process.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;

/// The subscriber of a test's session.
type Sub = zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

/// Starts `auvms play file --connect <a listening session in this process> flags`, its output
/// piped, with the session subscribed to `listen_to`; `gather` takes what arrives (and the
/// player, to wait for), and what it returns is returned once the session is closed.
fn play_with<R>(
    file: &std::path::Path,
    listen_to: &str,
    flags: &[&str],
    gather: impl FnOnce(&Sub, std::process::Child) -> R,
) -> R {
    let bus = common::TestSession::listen();
    let endpoint = bus.endpoint.clone();
    let sub = bus.subscribe(listen_to);
    let mut args = vec!["play", file.to_str().unwrap(), "--connect", &endpoint];
    args.extend_from_slice(flags);
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_auvms"))
        .args(&args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let got = gather(&sub, child);
    bus.close();
    got
}

/// Plays `file` with `flags` into a listening session in this process, subscribed to
/// `listen_to`; returns every (key, payload) received, in arrival order.
/// Waits for `want` messages (at most 30 s), then 300 ms more for any beyond them.
fn play_into(
    file: &std::path::Path,
    listen_to: &str,
    want: usize,
    flags: &[&str],
) -> Vec<(String, Vec<u8>)> {
    play_with(file, listen_to, flags, |sub, child| {
        let out = common::wait_output(child, std::time::Duration::from_secs(60));
        assert!(out.status.success(), "{}", common::stderr(&out));
        let mut got = Vec::new();
        collect(sub, want, |s| {
            got.push((
                s.key_expr().as_str().to_string(),
                s.payload().to_bytes().into_owned(),
            ))
        });
        got
    })
}

#[test]
fn play_sends_the_recorded_messages_again_selected_windowed_and_remapped() {
    let _any = common::parallel();
    let (dir, a, bytes) = common::recorded_in_temp("play-src", "a.mcap", "2");
    let recorded: Vec<(u64, Vec<u8>)> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == "auvms/play-src/arm/command")
        .map(|m| (m.publish_time, m.data.into_owned()))
        .collect();
    assert_eq!(recorded.len(), 40);
    // Every command, in order, byte for byte, on the remapped key.
    let got = play_into(
        &a,
        "auvms/replayed/**",
        40,
        &[
            "--speed",
            "10",
            "--keys",
            "auvms/*/arm/command",
            "--remap",
            "auvms/play-src=auvms/replayed",
        ],
    );
    assert_eq!(
        got.len(),
        40,
        "{:?}",
        got.iter().map(|g| &g.0).collect::<Vec<_>>()
    );
    for ((key, data), (_, want)) in got.iter().zip(&recorded) {
        assert_eq!(key, "auvms/replayed/arm/command");
        assert_eq!(data, want);
    }
    // A recording of schema version 1 is played in today's version: byte for byte what
    // today's encoder writes for the same message, so today's components take it.
    let a_v1 = dir.path().join("a-v1.mcap");
    common::downgrade_to_v1(&a, &a_v1);
    let got = play_into(
        &a_v1,
        "auvms/play-src/arm/command",
        40,
        &["--speed", "10", "--keys", "auvms/*/arm/command"],
    );
    assert_eq!(got.len(), 40);
    for ((_, data), (_, want)) in got.iter().zip(&recorded) {
        assert_eq!(String::from_utf8_lossy(data), String::from_utf8_lossy(want));
    }
    // A window by publish time: steps 20..30 (1.0 s to 1.5 s of a 20 Hz run).
    let got = play_into(
        &a,
        "auvms/play-src/arm/command",
        10,
        &["--speed", "10", "--start", "1", "--end", "1.5"],
    );
    let ks: Vec<u64> = got
        .iter()
        .map(|(_, d)| {
            protocol::decode::<protocol::ArmCommand>(d)
                .unwrap()
                .header
                .k
        })
        .collect();
    assert_eq!(ks, (20..30).collect::<Vec<_>>());
    // --loop: the window again and again until SIGINT, then a clean exit.
    let got = play_looped(&a, "auvms/play-src/arm/command", 30);
    let ks: Vec<u64> = got
        .iter()
        .map(|d| {
            protocol::decode::<protocol::ArmCommand>(d)
                .unwrap()
                .header
                .k
        })
        .collect();
    assert!(ks.len() >= 30);
    for (i, k) in ks.iter().enumerate() {
        assert_eq!(*k, (i % 5) as u64, "pass {} of the 5-message window", i / 5);
    }
    // Bad flags: clear errors, no panic.
    for (flags, want) in [
        (vec!["--speed", "0"], "--speed 0: must be > 0"),
        (vec!["--remap", "nonsense"], "is not FROM=TO"),
        (vec!["--keys", "auvms/nothing/here"], "nothing to play"),
        (vec!["--start", "2", "--end", "1"], "must be after --start"),
    ] {
        let mut args = vec!["play", a.to_str().unwrap()];
        args.extend_from_slice(&flags);
        let out = common::auvms(&args);
        assert!(!out.status.success(), "{flags:?}");
        assert!(
            common::stderr(&out).contains(want),
            "{flags:?}: {}",
            common::stderr(&out)
        );
    }
}

/// Plays steps 0..5 of `file` in a loop into this process until at least `want` messages on
/// `key` have arrived, then stops the player with SIGINT; returns the payloads in order.
fn play_looped(file: &std::path::Path, key: &str, want: usize) -> Vec<Vec<u8>> {
    let flags = ["--keys", key, "--end", "0.25", "--speed", "5", "--loop"];
    play_with(file, key, &flags, |sub, child| {
        let mut got = Vec::new();
        let until = std::time::Instant::now() + std::time::Duration::from_secs(60);
        while got.len() < want && std::time::Instant::now() < until {
            match sub.try_recv() {
                Ok(Some(s)) => got.push(s.payload().to_bytes().into_owned()),
                _ => std::thread::sleep(std::time::Duration::from_millis(5)),
            }
        }
        let pid = child.id().to_string();
        std::process::Command::new("kill")
            .args(["-INT", &pid])
            .status()
            .unwrap();
        let out = common::wait_output(child, std::time::Duration::from_secs(30));
        assert!(out.status.success(), "{}", common::stderr(&out));
        assert!(
            common::stderr(&out).contains("(stopped)"),
            "{}",
            common::stderr(&out)
        );
        got
    })
}

#[test]
fn a_recorded_sea_played_into_a_new_predictor_gives_the_in_process_forecasts() {
    let _any = common::parallel();
    use predictor::PredictorSpec;
    let (_dir, a, bytes) = common::recorded_in_temp("feed-src", "a.mcap", "2");
    // The recorded samples, in step order.
    let mut samples: Vec<protocol::Disturbance> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == "auvms/feed-src/disturbance")
        .map(|m| protocol::decode(&m.data).unwrap())
        .collect();
    samples.sort_by_key(|d| d.header.k);
    samples.dedup_by_key(|d| d.header.k);
    assert_eq!(samples.len(), 41);

    // A listening session here; a new AR(3) predictor on robot "feed" joins it, and the
    // recording's disturbance stream is played to it under that robot's keys.
    let bus = common::TestSession::listen();
    let endpoint = bus.endpoint.clone();
    let keys = protocol::Keys::new("feed").unwrap();
    let sub = bus.subscribe(&keys.forecast("ar3"));
    let mut predictor = std::process::Command::new(env!("CARGO_BIN_EXE_auvms"))
        .args([
            "predictor",
            "--model",
            "ar3",
            "--robot",
            "feed",
            "--clock",
            "lockstep",
            "--connect",
            &endpoint,
        ])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let up = bus.wait_alive(
        &keys.alive_of("predictor", "ar3"),
        std::time::Duration::from_secs(30),
    );
    assert!(up, "the predictor came up");
    common::auvms_ok(&[
        "play",
        a.to_str().unwrap(),
        "--connect",
        &endpoint,
        "--keys",
        "auvms/feed-src/disturbance",
        "--remap",
        "auvms/feed-src=auvms/feed",
        "--speed",
        "5",
    ]);
    let mut got: std::collections::BTreeMap<u64, protocol::Forecast> = Default::default();
    collect(&sub, samples.len(), |s| {
        let f: protocol::Forecast = protocol::decode(&s.payload().to_bytes()).unwrap();
        got.insert(f.start_step, f);
    });
    let _ = predictor.kill();
    let _ = predictor.wait();
    bus.close();

    // The same predictor in this process over the same samples: the same forecasts, bit for
    // bit, for every step (window 12 and N + 2 = 5 steps: the reference scenario's).
    let mut p = PredictorSpec::Ar(3).build(6, 12).unwrap();
    let mut buf = vec![0.0; 5 * 6];
    assert_eq!(
        got.len(),
        samples.len(),
        "a forecast for every played sample"
    );
    for d in &samples {
        if let (Some(nu), Some(t)) = (d.nu, d.sample_t_secs) {
            p.observe(t, &nu).unwrap();
        }
        p.forecast(5, &mut buf).unwrap();
        let f = &got[&d.header.k];
        let flat: Vec<u64> = f.steps.iter().flatten().map(|x| x.to_bits()).collect();
        assert_eq!(
            flat,
            buf.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            "step {}",
            d.header.k
        );
    }
}

/// Hands `sub`'s samples to `take` until `want` have come (at most 30 s), then for 300 ms more
/// (so that a test sees any beyond the expected).
fn collect(sub: &Sub, want: usize, mut take: impl FnMut(zenoh::sample::Sample)) {
    let start = std::time::Instant::now();
    let mut n = 0;
    let mut enough_at: Option<std::time::Instant> = None;
    loop {
        if let Some(t) = enough_at {
            if t.elapsed() > std::time::Duration::from_millis(300) {
                break;
            }
        } else if start.elapsed() > std::time::Duration::from_secs(30) {
            break;
        }
        match sub.try_recv() {
            Ok(Some(s)) => {
                take(s);
                n += 1;
                if n >= want && enough_at.is_none() {
                    enough_at = Some(std::time::Instant::now());
                }
            }
            _ => std::thread::sleep(std::time::Duration::from_millis(5)),
        }
    }
}
