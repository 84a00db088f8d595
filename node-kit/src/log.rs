//! The process's log lines on the wire: a tracing [`Layer`] that hands each event (at INFO or
//! above, not Zenoh's own) to a bounded queue, and a publisher thread that sends them as
//! [`protocol::LogLine`] on `auvms/<robot>/log/<component>/<id>`.
//!
//! Bounded and never in the way: the layer never blocks the thread that logs (a lock it cannot
//! take at once, a full queue, or more than [`MAX_LINES_PER_SEC`] lines in a second of wall
//! time is a dropped line, counted and reported in the next line's `dropped`); it ignores the
//! events of the publisher thread itself and of Zenoh's crates (which log about the
//! publishing), so that publishing a line never makes another. Nothing is queued before a
//! publisher is attached ([`publish_logs`]) or after it is dropped.

use std::cell::Cell;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Mutex, OnceLock};
use std::time::Duration;

use anyhow::Context as _;
use protocol::{Keys, LogLine, MAX_LOG_MESSAGE_BYTES, MAX_LOG_NAME_BYTES};
use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::filter::{LevelFilter, Targets};
use tracing_subscriber::layer::{Context, Filter, Layer};
use tracing_subscriber::registry::LookupSpan;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::Wait;

use crate::{epoch_ns, Source};

/// Lines the queue between the layer and the publisher holds.
pub const LOG_QUEUE: usize = 256;
/// Lines published per second of wall time at most; more are dropped (and counted).
pub const MAX_LINES_PER_SEC: u32 = 50;

/// One event, as the layer took it.
#[derive(Debug, Clone, PartialEq)]
pub struct LogEvent {
    /// When, epoch ns.
    pub stamp_ns: u64,
    /// `ERROR` .. `TRACE`.
    pub level: &'static str,
    /// The tracing target.
    pub target: String,
    /// The message and the other fields.
    pub message: String,
    /// Source file.
    pub file: Option<&'static str>,
    /// Line.
    pub line: Option<u32>,
}

thread_local! {
    /// Set on the publisher thread: its own events are never queued.
    static PUBLISHING: Cell<bool> = const { Cell::new(false) };
}

/// The shared state between the layer and the publisher: the queue's sending side (while a
/// publisher is attached), the rate window and the drop count.
#[derive(Debug)]
pub struct LogHub {
    sender: Mutex<Option<SyncSender<LogEvent>>>,
    dropped: AtomicU64,
    window_sec: AtomicU64,
    in_window: AtomicU32,
    max_per_sec: u32,
}

impl LogHub {
    /// A hub that lets at most `max_per_sec` lines a second through.
    pub const fn new(max_per_sec: u32) -> Self {
        Self {
            sender: Mutex::new(None),
            dropped: AtomicU64::new(0),
            window_sec: AtomicU64::new(0),
            in_window: AtomicU32::new(0),
            max_per_sec,
        }
    }

    /// Lines dropped so far (lock busy, queue full, over the rate).
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Starts queueing, into a new queue of `capacity` lines (an earlier one is closed).
    pub fn attach(&self, capacity: usize) -> Receiver<LogEvent> {
        let (tx, rx) = sync_channel(capacity.max(1));
        if let Ok(mut s) = self.sender.lock() {
            *s = Some(tx);
        }
        rx
    }

    /// Stops queueing; the publisher drains what is queued and ends.
    pub fn detach(&self) {
        if let Ok(mut s) = self.sender.lock() {
            *s = None;
        }
    }

    fn drop_one(&self) {
        self.dropped.fetch_add(1, Ordering::Relaxed);
    }

    /// Whether one more line fits in this second (wall time `now_ns`).
    fn within_rate(&self, now_ns: u64) -> bool {
        let sec = now_ns / 1_000_000_000;
        if self.window_sec.swap(sec, Ordering::Relaxed) != sec {
            self.in_window.store(0, Ordering::Relaxed);
        }
        self.in_window.fetch_add(1, Ordering::Relaxed) < self.max_per_sec
    }

    /// Queues the event `make` builds, if a publisher is attached, without ever blocking.
    pub fn offer(&self, now_ns: u64, make: impl FnOnce() -> LogEvent) {
        if PUBLISHING.with(Cell::get) {
            return;
        }
        let Ok(guard) = self.sender.try_lock() else {
            self.drop_one();
            return;
        };
        let Some(tx) = guard.as_ref() else {
            return; // no publisher: nothing is published, nothing is dropped
        };
        if !self.within_rate(now_ns) {
            self.drop_one();
            return;
        }
        match tx.try_send(make()) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => self.drop_one(),
        }
    }
}

/// The process's hub, which [`layer`] and [`publish_logs`] share.
pub fn hub() -> &'static LogHub {
    static HUB: OnceLock<LogHub> = OnceLock::new();
    HUB.get_or_init(|| LogHub::new(MAX_LINES_PER_SEC))
}

/// The layer that offers every event it sees to a [`LogHub`].
#[derive(Debug, Clone, Copy)]
pub struct LogLayer {
    hub: &'static LogHub,
}

impl LogLayer {
    /// A layer feeding `hub`.
    pub fn new(hub: &'static LogHub) -> Self {
        Self { hub }
    }
}

/// Collects an event's message and its other fields as `name=value`.
#[derive(Default)]
struct Text {
    message: String,
    fields: String,
}

impl Visit for Text {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        use std::fmt::Write as _;
        if field.name() == "message" {
            let _ = write!(self.message, "{value:?}");
        } else {
            let _ = write!(self.fields, " {}={value:?}", field.name());
        }
    }

    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" {
            self.message.push_str(value);
        } else {
            self.fields.push_str(&format!(" {}={value}", field.name()));
        }
    }
}

/// `s` cut to at most `max` bytes, at a character boundary.
fn cut(mut s: String, max: usize) -> String {
    if s.len() > max {
        let mut at = max;
        while !s.is_char_boundary(at) {
            at -= 1;
        }
        s.truncate(at);
    }
    s
}

fn level_name(l: &Level) -> &'static str {
    match *l {
        Level::ERROR => "ERROR",
        Level::WARN => "WARN",
        Level::INFO => "INFO",
        Level::DEBUG => "DEBUG",
        Level::TRACE => "TRACE",
    }
}

/// Whether a target is Zenoh's own (never published: it logs about the publishing).
fn is_zenoh(target: &str) -> bool {
    target.starts_with("zenoh")
}

impl<S: Subscriber> Layer<S> for LogLayer {
    fn on_event(&self, event: &Event<'_>, _ctx: Context<'_, S>) {
        let meta = event.metadata();
        if is_zenoh(meta.target()) {
            return;
        }
        self.hub.offer(epoch_ns(), || {
            let mut text = Text::default();
            event.record(&mut text);
            text.message.push_str(&text.fields);
            LogEvent {
                stamp_ns: epoch_ns(),
                level: level_name(meta.level()),
                target: cut(meta.target().to_string(), MAX_LOG_NAME_BYTES),
                message: cut(text.message, MAX_LOG_MESSAGE_BYTES),
                file: meta.file().filter(|f| f.len() <= MAX_LOG_NAME_BYTES),
                line: meta.line(),
            }
        });
    }
}

/// The events published: INFO and above, none of Zenoh's crates.
pub fn published_events<S>() -> impl Filter<S> {
    Targets::new()
        .with_default(LevelFilter::INFO)
        .with_target("zenoh", LevelFilter::OFF)
        // The live view's WebSocket server logs every bad message a viewer sends: a peer
        // could flood the log.
        .with_target("foxglove", LevelFilter::OFF)
}

/// The layer to add to the process's tracing subscriber (once, at start-up): it feeds the
/// process's [`hub`] with the events [`published_events`] lets through.
pub fn layer<S>() -> impl Layer<S>
where
    S: Subscriber + for<'a> LookupSpan<'a>,
{
    LogLayer::new(hub()).with_filter(published_events())
}

/// The line `e` as a message of `source`, with the process's drop count so far.
pub fn log_line(source: &Source, e: LogEvent, dropped: u64) -> LogLine {
    LogLine {
        header: source.header(0, e.stamp_ns),
        level: e.level.to_string(),
        target: e.target,
        message: e.message,
        file: e.file.map(str::to_string),
        line: e.line,
        dropped,
    }
}

/// Publishes the process's log lines while it lives; dropping it stops the publishing (what
/// was queued is sent first, for at most half a second).
#[derive(Debug)]
pub struct LogPublisher {
    done: Receiver<()>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for LogPublisher {
    fn drop(&mut self) {
        hub().detach();
        let finished = matches!(
            self.done.recv_timeout(Duration::from_millis(500)),
            Ok(()) | Err(RecvTimeoutError::Disconnected)
        );
        if let (true, Some(t)) = (finished, self.thread.take()) {
            let _ = t.join();
        }
    }
}

/// Starts publishing this process's log lines (the events of [`layer`]) on
/// `auvms/<robot>/log/<component>/<id>`, from a thread of its own, data priority, dropped
/// rather than queued when the network is congested.
pub async fn publish_logs(
    session: &zenoh::Session,
    keys: &Keys,
    component: &str,
    id: &str,
) -> anyhow::Result<LogPublisher> {
    protocol::validate_chunk("component", component).map_err(anyhow::Error::msg)?;
    let source = Source::new(id)?;
    let key = keys.log(component, id);
    let publisher = session
        .declare_publisher(key.clone())
        .priority(Priority::DataLow)
        .congestion_control(CongestionControl::Drop)
        .await
        .map_err(|e| anyhow::anyhow!("cannot declare the log publisher on {key}: {e}"))?;
    let rx = hub().attach(LOG_QUEUE);
    let (done_tx, done) = sync_channel(1);
    let thread = std::thread::Builder::new()
        .name("log-publisher".into())
        .spawn(move || {
            PUBLISHING.with(|p| p.set(true));
            while let Ok(e) = rx.recv() {
                let line = log_line(&source, e, hub().dropped());
                // A failed put is not logged (that would be a line about publishing lines).
                let _ = publisher.put(protocol::encode(&line)).wait();
            }
            let _ = publisher.undeclare().wait();
            let _ = done_tx.send(());
        })
        .context("cannot start the log publisher thread")?;
    Ok(LogPublisher {
        done,
        thread: Some(thread),
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use tracing_subscriber::layer::SubscriberExt;

    fn leaked(max_per_sec: u32) -> &'static LogHub {
        Box::leak(Box::new(LogHub::new(max_per_sec)))
    }

    #[test]
    fn events_are_queued_only_while_attached_and_over_the_rate_or_queue_are_counted() {
        let hub = leaked(5);
        let subscriber =
            tracing_subscriber::registry().with(LogLayer::new(hub).with_filter(published_events()));
        tracing::subscriber::with_default(subscriber, || {
            tracing::warn!("before any publisher");
            assert_eq!(hub.dropped(), 0);
            let rx = hub.attach(3);
            tracing::info!(k = 7, "planned");
            tracing::debug!("not published: below INFO");
            tracing::warn!(target: "zenoh_transport::unicast", "not published: zenoh");
            let first = rx.try_recv().unwrap();
            assert_eq!(first.level, "INFO");
            assert_eq!(first.message, "planned k=7");
            assert!(first.target.starts_with("node_kit"));
            assert!(first.file.is_some_and(|f| f.ends_with("log.rs")) && first.line.is_some());
            assert!(rx.try_recv().is_err());
            // Queue of 3: the 4th and 5th are dropped; then the rate cap (5 a second) drops
            // the rest of this second's lines. Nothing ever blocks.
            for i in 0..20 {
                tracing::error!("flood {i}");
            }
            let queued: Vec<LogEvent> = rx.try_iter().collect();
            assert_eq!(queued.len(), 3);
            let dropped = hub.dropped();
            assert_eq!(dropped, 17);
            hub.detach();
            tracing::error!("after the publisher");
            assert_eq!(hub.dropped(), dropped);
        });
    }

    #[test]
    fn the_rate_window_restarts_each_second() {
        let hub = leaked(2);
        let _rx = hub.attach(100);
        let make = || LogEvent {
            stamp_ns: 0,
            level: "INFO",
            target: "t".into(),
            message: "m".into(),
            file: None,
            line: None,
        };
        for _ in 0..5 {
            hub.offer(10_000_000_000, make);
        }
        assert_eq!(hub.dropped(), 3);
        for _ in 0..2 {
            hub.offer(11_000_000_000, make);
        }
        assert_eq!(hub.dropped(), 3);
    }

    #[test]
    fn long_messages_are_cut_at_a_character_boundary() {
        let s = cut("é".repeat(3000), MAX_LOG_MESSAGE_BYTES);
        assert!(s.len() <= MAX_LOG_MESSAGE_BYTES && s.len() >= MAX_LOG_MESSAGE_BYTES - 1);
        let line = log_line(
            &Source::new("p").unwrap(),
            LogEvent {
                stamp_ns: 9,
                level: "WARN",
                target: "x".into(),
                message: s,
                file: Some("f.rs"),
                line: Some(1),
            },
            4,
        );
        let decoded: LogLine = protocol::decode(&protocol::encode(&line)).unwrap();
        assert_eq!(decoded.dropped, 4);
        assert_eq!(decoded.header.stamp_ns, 9);
    }
}
