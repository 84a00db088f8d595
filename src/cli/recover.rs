//! `auvms recover IN OUT`: a cut-off recording rewritten as a complete MCAP file.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::Args;

/// Make a cut-off recording complete again: for a file whose recorder was killed (kill -9, a
/// power cut) or stopped writing because the disk was full.
///
/// Such a file holds complete chunks, then a cut-off tail, and no summary or index: the auvms
/// readers (report, evaluate, play, --motion) read it to its last complete chunk, but
/// indexed readers (Foxglove, the Python mcap library's make_reader) need the index. recover
/// reads IN to its last complete chunk and writes OUT with every message of those chunks
/// (exact log and publish times and bytes), the same schemas, channels and metadata, and the
/// summary and index. IN is only read. A complete IN is copied the same way ("already
/// complete").
///
/// Example: auvms recover recordings/spir-cut.mcap recordings/spir-fixed.mcap
#[derive(Args, Debug)]
pub struct RecoverArgs {
    /// The cut-off recording (.mcap).
    #[arg(value_name = "IN")]
    input: PathBuf,
    /// Where to write the complete recording (must differ from IN; write it to a disk with
    /// room).
    #[arg(value_name = "OUT")]
    output: PathBuf,
    /// Overwrite OUT if it exists.
    #[arg(long)]
    force: bool,
}

/// Whether `a` and `b` name the same file (both exist) or the same path.
fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
        _ => a == b,
    }
}

/// Runs `auvms recover`.
pub fn run(a: RecoverArgs) -> anyhow::Result<()> {
    let (input, output) = (a.input.display(), a.output.display());
    if same_file(&a.input, &a.output) {
        bail!(
            "IN and OUT are the same file ({input}): recover never writes over its input; \
             name another OUT"
        );
    }
    let bytes = std::fs::read(&a.input).with_context(|| format!("cannot read {input}"))?;
    if a.output.exists() && !a.force {
        bail!("{output} exists: pass --force to overwrite it, or name another OUT");
    }
    let dir = match a.output.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    // Written beside OUT and renamed over it at the end: a failure leaves OUT as it was.
    let tmp = tempfile::Builder::new()
        .prefix(".auvms-recover-")
        .suffix(".mcap")
        .tempfile_in(&dir)
        .with_context(|| format!("cannot write in {} (for {output})", dir.display()))?;
    let mut out = BufWriter::new(tmp);
    let name = input.to_string();
    let report = match recorder::recover(&name, &bytes, &mut out) {
        Ok(r) => r,
        Err(e @ recorder::ReadError::Write { .. }) => {
            bail!("{e} (writing {output}: is there room on its disk?)")
        }
        Err(e) => bail!("{e}: nothing to recover (recover takes auvms recordings)"),
    };
    out.flush()
        .with_context(|| format!("cannot write {output} (is there room on its disk?)"))?;
    let tmp = out
        .into_inner()
        .map_err(|e| anyhow::anyhow!("cannot write {output}: {}", e.error()))?;
    tmp.as_file()
        .sync_all()
        .with_context(|| format!("cannot write {output} (is there room on its disk?)"))?;
    let persisted = if a.force {
        tmp.persist(&a.output)
    } else {
        tmp.persist_noclobber(&a.output)
    };
    persisted.map_err(|e| anyhow::anyhow!("cannot write {output}: {}", e.error))?;
    let what = format!(
        "{} messages on {} channels ({} schemas, {} metadata records, {} attachments)",
        report.messages, report.channels, report.schemas, report.metadata, report.attachments
    );
    if report.already_complete {
        println!("{input} is already complete: copied its {what} into {output}");
    } else {
        println!(
            "recovered {what} from {input} into {output}, with its summary and index; dropped \
             the {} bytes of its cut-off tail (a partial chunk or record)",
            report.dropped_bytes
        );
    }
    Ok(())
}
