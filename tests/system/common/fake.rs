//! A fake peer in Python (`tests/fakes/*.py`): started with its arguments, its events (one
//! JSON object per line of its standard output) collected by a thread, killed when dropped.

use std::io::BufRead;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::workspace_root;

/// A running fake.
pub struct FakePeer {
    child: Child,
    events: Arc<Mutex<Vec<serde_json::Value>>>,
}

impl FakePeer {
    /// `python3 tests/fakes/<script> <args>`.
    pub fn start(script: &str, args: &[&str]) -> Self {
        Self::start_with_path(script, args, None)
    }

    /// The same with `python_path` first on Python's path (another version of a package).
    pub fn start_with_path(
        script: &str,
        args: &[&str],
        python_path: Option<&std::path::Path>,
    ) -> Self {
        let mut cmd = Command::new("python3");
        if let Some(p) = python_path {
            cmd.env("PYTHONPATH", p);
        }
        let mut child = cmd
            .arg(workspace_root().join("tests/fakes").join(script))
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("python3 runs the fake");
        let out = child.stdout.take().expect("piped");
        let events = Arc::new(Mutex::new(Vec::new()));
        let sink = events.clone();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(out).lines().map_while(Result::ok) {
                if let Ok(v) = serde_json::from_str(&line) {
                    sink.lock().expect("events").push(v);
                }
            }
        });
        Self { child, events }
    }

    /// The events so far.
    pub fn events(&self) -> Vec<serde_json::Value> {
        self.events.lock().expect("events").clone()
    }

    /// Waits up to `timeout` for an event named `name`.
    #[track_caller]
    pub fn wait_event(&self, name: &str, timeout: Duration) -> serde_json::Value {
        let until = Instant::now() + timeout;
        loop {
            if let Some(e) = self.events().into_iter().find(|e| e["event"] == name) {
                return e;
            }
            assert!(
                Instant::now() < until,
                "no '{name}' event from the fake within {timeout:?}"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Stops it; its events.
    pub fn stop(mut self) -> Vec<serde_json::Value> {
        let _ = self.child.kill();
        let _ = self.child.wait();
        // Let the reader thread take the last lines.
        std::thread::sleep(Duration::from_millis(50));
        self.events()
    }
}

impl Drop for FakePeer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
