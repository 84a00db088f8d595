//! `auvms play`: a recording's messages sent again (open loop) on their recorded keys, on the
//! timing of their publish times (or scaled), for a viewer, another tool, or a predictor under
//! test that only listens. What to send and when is the recorder crate's plan; this is the
//! sending and the sleeping.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use crate::{PlayItem, PlayWindow, Recording, Remap};
use zenoh::key_expr::KeyExpr;

/// Options of a playback.
#[derive(Debug, Clone)]
pub struct PlayOptions {
    /// Speed factor on the recorded timing (2 = twice as fast).
    pub speed: f64,
    /// Start again from the beginning at the end, until stopped.
    pub looped: bool,
    /// Which part of the recording.
    pub window: PlayWindow,
    /// Only topics intersecting this key expression [all].
    pub keys: Option<String>,
    /// Key prefix rewrites, first match wins.
    pub remap: Vec<Remap>,
    /// Wait this long for a subscriber to any played key before the first message.
    pub wait_for_subscriber: Duration,
}

/// What a playback did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PlayReport {
    /// Messages sent.
    pub published: u64,
    /// Passes over the recording completed.
    pub passes: u64,
    /// Whether it was stopped by a signal.
    pub interrupted: bool,
}

/// The plan of `rec` under `opts`, with the key selector and the remapped keys checked.
pub fn plan(rec: &Recording, opts: &PlayOptions) -> anyhow::Result<Vec<PlayItem>> {
    if !(opts.speed.is_finite() && opts.speed > 0.0) {
        anyhow::bail!("--speed {}: must be > 0", opts.speed);
    }
    if let (Some(s), Some(e)) = (opts.window.start_secs, opts.window.end_secs) {
        if e <= s {
            anyhow::bail!("--end {e} must be after --start {s}");
        }
    }
    let selector = match &opts.keys {
        Some(k) => Some(
            KeyExpr::try_from(k.as_str())
                .map_err(|e| anyhow::anyhow!("--keys '{k}' is not a key expression: {e}"))?,
        ),
        None => None,
    };
    let select = |topic: &str| match (&selector, KeyExpr::try_from(topic)) {
        (_, Err(_)) => false,
        (None, Ok(_)) => true,
        (Some(sel), Ok(k)) => sel.intersects(&k),
    };
    let items = crate::plan(rec, &opts.window, select, &opts.remap);
    for item in &items {
        if KeyExpr::try_from(item.key.as_str()).is_err() {
            anyhow::bail!(
                "--remap makes '{}' out of '{}': not a valid key expression",
                item.key,
                rec.messages[item.index].topic
            );
        }
    }
    Ok(items)
}

/// Plays `items` of `rec` until the end (or forever with `looped`) or `shutdown`; `progress`
/// is called with the messages sent so far in the current pass.
pub async fn run(
    rec: &Recording,
    items: &[PlayItem],
    opts: &PlayOptions,
    session: &zenoh::Session,
    shutdown: impl std::future::Future<Output = ()>,
    progress: impl Fn(u64),
) -> anyhow::Result<PlayReport> {
    tokio::pin!(shutdown);
    let payloads = current_payloads(rec, items)?;
    let mut publishers: HashMap<&str, zenoh::pubsub::Publisher<'static>> = HashMap::new();
    for item in items {
        if !publishers.contains_key(item.key.as_str()) {
            let p = session
                .declare_publisher(item.key.clone())
                .await
                .map_err(|e| anyhow::anyhow!("cannot publish on {}: {e}", item.key))?;
            publishers.insert(item.key.as_str(), p);
        }
    }
    let mut report = PlayReport::default();
    if items.is_empty() {
        return Ok(report);
    }
    // Wait for a listener, so that the first messages are not sent into the void.
    let wait_until = Instant::now() + opts.wait_for_subscriber;
    loop {
        let mut matched = false;
        for p in publishers.values() {
            if p.matching_status().await.is_ok_and(|m| m.matching()) {
                matched = true;
                break;
            }
        }
        if matched {
            break;
        }
        if Instant::now() >= wait_until {
            tracing::warn!(
                "no subscriber to any played key after {:?}: playing anyway",
                opts.wait_for_subscriber
            );
            break;
        }
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(20)) => {}
            _ = &mut shutdown => { report.interrupted = true; return Ok(report); }
        }
    }
    loop {
        let started = Instant::now();
        for (n, item) in items.iter().enumerate() {
            let due = started + Duration::from_secs_f64(item.offset_ns as f64 * 1e-9 / opts.speed);
            if due > Instant::now() {
                tokio::select! {
                    _ = tokio::time::sleep_until(due.into()) => {}
                    _ = &mut shutdown => { report.interrupted = true; return Ok(report); }
                }
            }
            if let Some(p) = publishers.get(item.key.as_str()) {
                if let Err(e) = p.put(payloads[n].to_vec()).await {
                    tracing::warn!("put on {}: {e}", item.key);
                    continue;
                }
                report.published += 1;
            }
            progress(n as u64 + 1);
        }
        report.passes += 1;
        if !opts.looped {
            break;
        }
    }
    // Let the last messages leave before the session closes.
    tokio::time::sleep(Duration::from_millis(200)).await;
    Ok(report)
}

/// The payload to send for each item, in today's schema version: a typed message of an older
/// readable version is upgraded and encoded again (today's components drop other versions);
/// one that cannot be is an error naming it, before anything is sent.
fn current_payloads<'a>(
    rec: &'a crate::Recording,
    items: &[crate::PlayItem],
) -> anyhow::Result<Vec<std::borrow::Cow<'a, [u8]>>> {
    items
        .iter()
        .map(|item| {
            let m = &rec.messages[item.index];
            let Some(type_name) = m.schema.as_deref().filter(|t| protocol::MESSAGE_TYPES.contains(t)) else {
                return Ok(std::borrow::Cow::Borrowed(m.data.as_slice()));
            };
            protocol::upgrade_payload(type_name, &m.data).map_err(|e| {
                    anyhow::anyhow!(
                        "message {} on {} ({type_name}, log time {} ns) cannot be played as schema version {}: {e}",
                        item.index,
                        m.topic,
                        m.log_time_ns,
                        protocol::SCHEMA_VERSION
                    )
                })
        })
        .collect()
}
