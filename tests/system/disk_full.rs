//! A recording that fills its disk, with real processes: `up` records onto a small tmpfs
//! mounted by the test, the disk fills early in the run, and the failure is reported at
//! once (the recorder's status, up's warning) while the run goes on to its end with the
//! same control figures as the in-process sweep. The cut-off file is read to its last
//! complete chunk by auvms and by the Python mcap library's stream reader (the same
//! messages), and after `auvms recover` by the Python indexed reader (the same messages
//! again). Also `auvms recover`'s refusals and errors.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use protocol::{decode, Keys, RecorderStatus};

/// A tmpfs mounted on a fresh temporary directory, unmounted when dropped (also when the
/// test fails).
struct Tmpfs {
    dir: tempfile::TempDir,
}

impl Tmpfs {
    /// Mounts a tmpfs of `size_bytes`; `None` (with the reason printed) where mounting is
    /// impossible (not root, no CAP_SYS_ADMIN), a failure under CI=true.
    fn mount(size_bytes: u64) -> Option<Self> {
        let dir = tempfile::tempdir().unwrap();
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size_bytes}")])
            .arg("tmpfs")
            .arg(dir.path())
            .output();
        match out {
            Ok(o) if o.status.success() => Some(Self { dir }),
            other => {
                let why = match other {
                    Ok(o) => String::from_utf8_lossy(&o.stderr).trim().to_string(),
                    Err(e) => format!("cannot run mount: {e}"),
                };
                assert!(
                    !common::in_ci(),
                    "CI=true and a tmpfs cannot be mounted (the test needs root): {why}"
                );
                println!("SKIP: cannot mount a tmpfs (run as root, or with CAP_SYS_ADMIN): {why}");
                None
            }
        }
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let unmounted = Command::new("umount")
            .arg(self.dir.path())
            .status()
            .is_ok_and(|s| s.success());
        if !unmounted {
            // Still busy (a process of a failed test): detach it now, gone when it closes.
            let _ = Command::new("umount")
                .arg("-l")
                .arg(self.dir.path())
                .status();
        }
    }
}

/// The messages of a file as the Python mcap library reads them: `stream` (the stream reader,
/// to the end of the file or its cut-off tail) or `indexed` (make_reader over the summary
/// and index, in file order). Prints `{"messages": N, "digest": sha256, "tail": error}`.
const PY_READ: &str = r#"
import hashlib, json, sys
from mcap.exceptions import EndOfFile, RecordLengthLimitExceeded
from mcap.records import Channel, Message
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
how, path = sys.argv[1], sys.argv[2]
digest, count, tail = hashlib.sha256(), 0, None
def add(topic, m):
    global count
    count += 1
    digest.update(topic.encode() + b"\0" + str(m.log_time).encode() + b"\0"
                  + str(m.publish_time).encode() + b"\0" + str(len(m.data)).encode() + b"\0")
    digest.update(m.data)
with open(path, "rb") as f:
    if how == "stream":
        topics = {}
        try:
            for r in StreamReader(f).records:
                if isinstance(r, Channel):
                    topics[r.id] = r.topic
                elif isinstance(r, Message):
                    add(topics[r.channel_id], r)
        except (EndOfFile, RecordLengthLimitExceeded) as e:
            # The cut-off tail: a partial chunk (its length still the writer's placeholder)
            # or a partial record.
            tail = type(e).__name__
    else:
        for _, channel, m in make_reader(f).iter_messages(log_time_order=False):
            add(channel.topic, m)
print(json.dumps({"messages": count, "digest": digest.hexdigest(), "tail": tail}))
"#;

fn py_read(how: &str, file: &Path) -> serde_json::Value {
    common::python_json(PY_READ, &[how, file.to_str().unwrap()])
}

/// The run: 300 s of lockstep (6,000 steps, about 12 s of wall time on the development
/// machine). Recorded, it takes about 1.3 kB a step (`up --clock lockstep --duration 30
/// --record r.mcap`: 792 kB for 600 steps), some 7.9 MB in all, so that a 2 MiB disk fills
/// after about a quarter of the run.
const DURATION_SECS: f64 = 300.0;
const DISK_BYTES: u64 = 2 << 20;

/// One line of a child's standard error, with when the test read it.
type Line = (Instant, String);

fn lines_of(pipe: impl Read + Send + 'static) -> std::thread::JoinHandle<Vec<Line>> {
    std::thread::spawn(move || {
        BufReader::new(pipe)
            .lines()
            .map_while(Result::ok)
            .map(|l| (Instant::now(), l))
            .collect()
    })
}

/// Every change of the file's size, with when it was seen (polled every 2 ms until `stop`).
fn watch_size(
    file: PathBuf,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<Vec<(Instant, u64)>> {
    std::thread::spawn(move || {
        let mut seen: Vec<(Instant, u64)> = Vec::new();
        while !stop.load(Ordering::Acquire) {
            if let Ok(m) = std::fs::metadata(&file) {
                if seen.last().is_none_or(|(_, s)| *s != m.len()) {
                    seen.push((Instant::now(), m.len()));
                }
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        seen
    })
}

/// A run onto a full disk, as seen from outside: what up and the recorder said, when, and
/// how the file grew.
struct FullRun {
    /// The temporary directory of the files that are not on the full disk.
    work: tempfile::TempDir,
    /// The recording, on the full disk.
    rec: PathBuf,
    /// up's `--json`.
    up_json: PathBuf,
    /// When up exited.
    ended: Instant,
    /// Every size of the recording, with when it was seen.
    sizes: Vec<(Instant, u64)>,
    /// up's standard error and output, line by line, with when each was read.
    err_lines: Vec<Line>,
    out_lines: Vec<Line>,
    /// The recorder's statuses, with when they arrived.
    received: Vec<(Instant, RecorderStatus)>,
}

impl FullRun {
    /// Runs up (lockstep, recorded onto `disk`) to its end, which must be a success.
    fn run(disk: &Tmpfs) -> Self {
        let work = tempfile::tempdir().unwrap();
        let rec = disk.path().join("run.mcap");
        let up_json = work.path().join("up.json");
        let robot = "diskfull";
        let bus = common::TestSession::listen();
        let statuses = bus.subscribe(&Keys::new(robot).unwrap().recorder_status());
        let stop = Arc::new(AtomicBool::new(false));
        let sizes = watch_size(rec.clone(), stop.clone());
        let mut up = common::Up::connecting(robot, &bus.endpoint)
            .lockstep()
            .duration(DURATION_SECS)
            .record(&rec)
            .json(&up_json)
            .spawn();
        let stderr = lines_of(up.0.stderr.take().unwrap());
        let stdout = lines_of(up.0.stdout.take().unwrap());
        // The recorder's statuses, with when they arrived, until up ends.
        let mut received: Vec<(Instant, RecorderStatus)> = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(240);
        let status = loop {
            if let Some(s) = statuses.recv_timeout(Duration::from_millis(50)).unwrap() {
                received.push((Instant::now(), decode(&s.payload().to_bytes()).unwrap()));
            }
            if let Some(status) = up.0.try_wait().unwrap() {
                break status;
            }
            if Instant::now() > deadline {
                panic!("up did not end within 240 s");
            }
        };
        let ended = Instant::now();
        stop.store(true, Ordering::Release);
        let run = Self {
            work,
            rec,
            up_json,
            ended,
            sizes: sizes.join().unwrap(),
            err_lines: stderr.join().unwrap(),
            out_lines: stdout.join().unwrap(),
            received,
        };
        // The run went to its end, and up exited normally: a full disk does not stop the arm.
        assert!(status.success(), "up failed: {}", run.err_text());
        bus.close();
        run
    }

    /// up's standard error.
    fn err_text(&self) -> String {
        let lines: Vec<&str> = self.err_lines.iter().map(|(_, l)| l.as_str()).collect();
        lines.join("\n")
    }

    /// When the file stopped growing, and its final size.
    fn stopped(&self) -> (Instant, u64) {
        *self.sizes.last().expect("the file was written")
    }

    /// The first status saying disk_full, with when it arrived.
    fn first_failed(&self) -> &(Instant, RecorderStatus) {
        self.received
            .iter()
            .find(|(_, s)| s.disk_full)
            .unwrap_or_else(|| panic!("no recorder status with disk_full: {:?}", self.received))
    }
}

#[test]
fn a_full_disk_is_reported_at_once_and_the_run_goes_on() {
    let _one = common::serial();
    let Some(disk) = Tmpfs::mount(DISK_BYTES) else {
        return;
    };
    let run = FullRun::run(&disk);

    // The file stopped growing, full, well before the end of the run.
    let (stopped, final_bytes) = run.stopped();
    assert!(
        final_bytes <= DISK_BYTES && final_bytes > DISK_BYTES / 2,
        "{final_bytes} bytes"
    );
    let run_after_secs = run.ended.duration_since(stopped).as_secs_f64();
    assert!(
        run_after_secs > 2.0,
        "the disk filled {run_after_secs:.2} s before the end"
    );
    reported_within_1_s(&run);
    statuses_before_and_after(&run);
    the_json_has_the_errors(&run);
    the_file_reads_to_its_last_chunk(&run);
}

/// Reported within 1 s of the file's last growth: up's warning line, and the recorder's
/// status on its key (published at once, not at its next second).
fn reported_within_1_s(run: &FullRun) {
    let (stopped, _) = run.stopped();
    let (warned, warning) = run
        .err_lines
        .iter()
        .find(|(_, l)| l.contains("auvms up: WARNING: the recording failed (the disk is full)"))
        .unwrap_or_else(|| panic!("no warning from up: {}", run.err_text()));
    assert!(warning.contains("No space left on device"), "{warning}");
    let (failed_at, first_failed) = run.first_failed();
    for (what, at) in [
        ("up's warning", *warned),
        ("the recorder's status", *failed_at),
    ] {
        // The file's size is polled every 2 ms: the report cannot come before it stopped.
        assert!(
            at + Duration::from_millis(20) >= stopped,
            "{what} came {:?} before the file stopped growing",
            stopped.duration_since(at)
        );
        let delay = at.saturating_duration_since(stopped);
        let signed_ms = if at >= stopped {
            delay.as_secs_f64() * 1e3
        } else {
            -stopped.duration_since(at).as_secs_f64() * 1e3
        };
        println!("{what} arrived {signed_ms:.1} ms after the file stopped growing (2 ms polls)");
        assert!(
            delay < Duration::from_secs(1),
            "{what} came {delay:?} after the disk filled"
        );
    }
    // Published at once, not at the recorder's next second: its stamp against the file's
    // last modification (the failed write), both on the wall clock.
    let modified_ns = std::fs::metadata(&run.rec)
        .unwrap()
        .modified()
        .unwrap()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as i128;
    let published_ms = (i128::from(first_failed.header.stamp_ns) - modified_ns) as f64 / 1e6;
    println!("the failure's status was published {published_ms:.1} ms after the failed write");
    assert!(
        (-5.0..250.0).contains(&published_ms),
        "the status saying disk_full was published {published_ms:.1} ms after the failed write"
    );
    assert_eq!(first_failed.write_failures, 1);
    let error = first_failed.error.as_deref().unwrap();
    assert!(
        error.contains("No space left on device") && error.contains("run.mcap"),
        "{error}"
    );
}

/// Statuses went out before the failure, and kept coming after it (once a second), with the
/// recorder counting what it could no longer write.
fn statuses_before_and_after(run: &FullRun) {
    let (failed_at, first_failed) = run.first_failed();
    let received = &run.received;
    assert!(
        received
            .iter()
            .any(|(at, s)| !s.disk_full && at < failed_at),
        "{received:?}"
    );
    let after: Vec<&RecorderStatus> = received
        .iter()
        .filter(|(at, _)| at > failed_at)
        .map(|(_, s)| s)
        .collect();
    let expected = run.ended.duration_since(*failed_at).as_secs_f64() - 1.5;
    assert!(
        after.len() as f64 >= expected,
        "{} statuses after the failure",
        after.len()
    );
    assert!(after.iter().all(|s| s.disk_full));
    assert!(after.last().unwrap().messages_unwritten > first_failed.messages_unwritten + 1000);
}

/// The recorder ran to the end and said how many messages it could not write; the control
/// figures are the in-process sweep's, bit for bit; `--json` has the errors.
fn the_json_has_the_errors(run: &FullRun) {
    let last_line = run
        .err_lines
        .iter()
        .map(|(_, l)| l)
        .find(|l| l.contains("then the recording failed (the disk is full):"))
        .unwrap_or_else(|| panic!("no final line from the recorder: {}", run.err_text()));
    let could_not: u64 = last_line
        .split(": ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{last_line}"));
    assert!(could_not > 0, "{last_line}");

    // The control figures are the in-process sweep's, bit for bit; --json has the errors.
    let up = common::read_json(&run.up_json);
    let zero = [
        "missed_ticks",
        "safe_stops",
        "dropped_messages",
        "limit_violations",
    ];
    common::bus::assert_up_is_the_sweep(&up, "ar2", 3, DURATION_SECS, &zero, "up onto a full disk");
    let errors = up["recording_errors"].as_u64().unwrap();
    let lost = up["recording_messages_lost"].as_u64().unwrap();
    assert!(errors > 0 && errors == lost + 1, "{up}");
    assert!(
        lost > 0 && lost <= could_not,
        "up: {lost}, the recorder: {could_not}"
    );
    assert_eq!(up["recording_disk_full"], true);
    assert!(up["recording_error"]
        .as_str()
        .unwrap()
        .contains("No space left on device"));
    assert!(
        run.out_lines.iter().any(|(_, l)| l.contains("| ar2 |")),
        "{:?}",
        run.out_lines
    );
}

/// The file, read to its last complete chunk: by auvms, by the Python stream reader to its
/// cut-off tail, and after recover by the Python indexed reader: the same messages.
fn the_file_reads_to_its_last_chunk(run: &FullRun) {
    let rec = &run.rec;
    let (_, first_failed) = run.first_failed();
    let bytes = std::fs::read(rec).unwrap();
    let read = recorder::read_recording("run.mcap", &bytes).unwrap();
    assert!(!read.complete);
    let n = read.messages.len() as u64;
    assert!(
        n >= first_failed.messages_written && n > 1000,
        "{n} messages"
    );
    let report = common::auvms_ok(&["report", rec.to_str().unwrap()]);
    let said = format!("({n} messages; cut off: read to its last complete chunk)");
    assert!(
        common::stdout(&report).contains(&said),
        "{}",
        common::stdout(&report)
    );
    let recorded_steps = read
        .messages
        .iter()
        .filter(|m| m.topic.ends_with("/sim/truth"))
        .count() as f64;
    let steps = DURATION_SECS / 0.05;
    assert!(
        recorded_steps > 0.05 * steps && recorded_steps < 0.6 * steps,
        "{recorded_steps} steps recorded: the disk did not fill well before the end"
    );
    // ... by the Python stream reader, to its cut-off tail ...
    let recovered = run.work.path().join("recovered.mcap");
    let out = common::auvms_ok(&[
        "recover",
        rec.to_str().unwrap(),
        recovered.to_str().unwrap(),
    ]);
    let said = common::stdout(&out);
    assert!(said.contains(&format!("recovered {n} messages")), "{said}");
    assert!(
        said.contains("cut-off tail") && !said.contains("the 0 bytes"),
        "{said}"
    );
    if !common::python_has("mcap", "pip install mcap") {
        return;
    }
    let stream = py_read("stream", rec);
    assert_eq!(stream["messages"], n, "{stream}");
    assert!(
        stream["tail"].is_string(),
        "the stream reader reached the cut: {stream}"
    );
    // ... and after recover, by the Python indexed reader: the same messages.
    let indexed = py_read("indexed", &recovered);
    assert_eq!(indexed["messages"], n, "{indexed}");
    assert_eq!(
        indexed["digest"], stream["digest"],
        "the same messages, times and bytes"
    );
    assert!(indexed["tail"].is_null());
}

#[test]
fn recover_refuses_to_overwrite_and_explains_bad_input() {
    let _any = common::parallel();
    let (dir, _, bytes) = common::recorded_in_temp("recover-cli", "whole.mcap", "2");
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let path = |p: &Path| p.to_str().unwrap().to_string();
    let fixed = dir.path().join("fixed.mcap");
    let run = |args: &[&str]| {
        let mut all = vec!["recover"];
        all.extend_from_slice(args);
        common::auvms(&all)
    };

    let out = run(&[&path(&cut), &path(&fixed)]);
    common::assert_succeeds_saying(&out, &["cut-off tail"]);
    let first = std::fs::read(&fixed).unwrap();
    // OUT exists: refused without --force, and left as it was.
    std::fs::write(&fixed, b"keep me").unwrap();
    let out = run(&[&path(&cut), &path(&fixed)]);
    common::assert_fails_saying(&out, &["exists: pass --force"]);
    assert_eq!(std::fs::read(&fixed).unwrap(), b"keep me");
    let out = run(&[&path(&cut), &path(&fixed), "--force"]);
    assert!(out.status.success(), "{}", common::stderr(&out));
    assert_eq!(std::fs::read(&fixed).unwrap(), first);
    // A complete file is copied, and says so.
    let copy = dir.path().join("copy.mcap");
    let out = run(&[&path(&fixed), &path(&copy)]);
    common::assert_succeeds_saying(&out, &["already complete"]);
    // IN == OUT, however spelt, even with --force: refused, IN untouched.
    let same = dir.path().join(".").join("cut.mcap");
    let out = run(&[&path(&cut), &path(&same), "--force"]);
    common::assert_fails_saying(&out, &["the same file"]);
    assert_eq!(std::fs::read(&cut).unwrap(), &bytes[..bytes.len() * 2 / 3]);
    // A missing file, a foreign file, an MCAP file of something else.
    let missing = dir.path().join("missing.mcap");
    let out = run(&[&path(&missing), &path(&dir.path().join("m.mcap"))]);
    common::assert_fails_saying(&out, &["cannot read", "missing.mcap"]);
    let foreign = dir.path().join("foreign.mcap");
    std::fs::write(&foreign, "t,u,v,w,p,q,r\n").unwrap();
    let out = run(&[&path(&foreign), &path(&dir.path().join("f.mcap"))]);
    common::assert_fails_saying(&out, &["not an MCAP file"]);
    assert!(!dir.path().join("f.mcap").exists());
    let mut w = mcap::Writer::new(std::io::Cursor::new(Vec::new())).unwrap();
    let channel = w
        .add_channel(0, "camera/image", "raw", &Default::default())
        .unwrap();
    let header = mcap::records::MessageHeader {
        channel_id: channel,
        sequence: 0,
        log_time: 0,
        publish_time: 0,
    };
    w.write_to_known_channel(&header, b"pixels").unwrap();
    w.finish().unwrap();
    let other = dir.path().join("camera.mcap");
    std::fs::write(&other, w.into_inner().into_inner()).unwrap();
    let out = run(&[&path(&other), &path(&dir.path().join("c.mcap"))]);
    common::assert_fails_saying(&out, &["not an auvms recording", "camera.mcap"]);
    let help = run(&["--help"]);
    let text = common::stdout(&help);
    assert!(
        text.contains("kill -9") && text.contains("disk was full"),
        "{text}"
    );
}
