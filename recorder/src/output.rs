//! The recorder's output, guarded: after the first failed write, seek or flush (a full disk,
//! an I/O error) nothing more reaches it, not even what the mcap writer writes when it is
//! dropped. The bytes on the output are then a valid prefix of a recording: complete chunks
//! followed by at most one partial record, which the tolerant reader reads to its last chunk.

use std::io::{self, Seek, SeekFrom, Write};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};

/// The first failure of the output.
#[derive(Debug, Clone)]
pub(crate) struct Failure {
    /// Its kind.
    pub kind: io::ErrorKind,
    /// Its message.
    pub message: String,
    /// The recording's bytes on the output when it failed.
    pub bytes_written: u64,
}

impl Failure {
    /// Whether the disk (or the file system's quota) is full.
    pub fn disk_full(&self) -> bool {
        self.kind == io::ErrorKind::StorageFull
            || self.message.contains("No space left on device")
            || self.message.contains("Disk quota exceeded")
    }
}

/// What the recorder sees of its output while the mcap writer owns it.
#[derive(Debug, Default)]
pub(crate) struct Status {
    /// The recording's bytes on the output so far: the furthest byte written, from where the
    /// output was when the recording started.
    bytes_written: AtomicU64,
    failure: OnceLock<Failure>,
}

impl Status {
    /// The recording's bytes on the output so far.
    pub fn bytes_written(&self) -> u64 {
        self.bytes_written.load(Ordering::Relaxed)
    }

    /// The first failure of the output, if it failed.
    pub fn failure(&self) -> Option<&Failure> {
        self.failure.get()
    }
}

/// A `Write + Seek` that stops for good at its first failure.
pub(crate) struct Guarded<W> {
    inner: W,
    /// Where the output was when the recording started.
    start: u64,
    /// Where it is now.
    pos: u64,
    status: Arc<Status>,
}

impl<W: Write + Seek> Guarded<W> {
    /// Guards `inner`, from where it is now.
    pub fn new(mut inner: W) -> io::Result<(Self, Arc<Status>)> {
        let start = inner.stream_position()?;
        let status = Arc::new(Status::default());
        let guarded = Self {
            inner,
            start,
            pos: start,
            status: status.clone(),
        };
        Ok((guarded, status))
    }
}

impl<W> Guarded<W> {
    /// The guarded output.
    pub fn into_inner(self) -> W {
        self.inner
    }

    fn refuse_after_failure(&self) -> io::Result<()> {
        match self.status.failure.get() {
            Some(f) => Err(io::Error::new(
                f.kind,
                format!(
                    "the output failed before ({}): nothing more is written",
                    f.message
                ),
            )),
            None => Ok(()),
        }
    }

    fn fail(&self, e: io::Error) -> io::Error {
        let _ = self.status.failure.set(Failure {
            kind: e.kind(),
            message: e.to_string(),
            bytes_written: self.status.bytes_written(),
        });
        e
    }

    fn advance(&mut self, n: usize) {
        self.pos += n as u64;
        self.status
            .bytes_written
            .fetch_max(self.pos.saturating_sub(self.start), Ordering::Relaxed);
    }
}

impl<W: Write> Write for Guarded<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.refuse_after_failure()?;
        match self.inner.write(buf) {
            Ok(0) if !buf.is_empty() => Err(self.fail(io::Error::new(
                io::ErrorKind::WriteZero,
                "the output took no more bytes",
            ))),
            Ok(n) => {
                self.advance(n);
                Ok(n)
            }
            // Retried by the caller; nothing was written.
            Err(e) if e.kind() == io::ErrorKind::Interrupted => Err(e),
            Err(e) => Err(self.fail(e)),
        }
    }

    fn flush(&mut self) -> io::Result<()> {
        self.refuse_after_failure()?;
        self.inner.flush().map_err(|e| self.fail(e))
    }
}

impl<W: Seek> Seek for Guarded<W> {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.refuse_after_failure()?;
        match self.inner.seek(pos) {
            Ok(p) => {
                self.pos = p;
                Ok(p)
            }
            Err(e) => Err(self.fail(e)),
        }
    }

    /// Where the output is, without asking it (a buffered writer would flush).
    fn stream_position(&mut self) -> io::Result<u64> {
        self.refuse_after_failure()?;
        Ok(self.pos)
    }
}
