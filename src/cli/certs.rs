//! `auvms certs`: the project CA and one certificate per component, for a secure tether.

use std::io::Write;
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::certs::{
    base_names, default_names, predictor_name, predictor_names, Ca, Issued, VALID_DAYS,
};

/// The id of the predictor `auvms up` starts when it is given none: the built-in scenario's
/// `predictor.model`, named by its spec (as `up` names it).
pub fn default_predictor_id() -> String {
    crate::scenario::Scenario::reference()
        .predictor
        .model
        .to_string()
}

/// Make the project CA and a certificate per component for Zenoh's TLS transport with mutual
/// authentication: `ca.pem`, `ca.key`, and `<name>.pem` + `<name>.key` for vehicle-sim,
/// planner, recorder, router, operator (switch, ps, play), viewer (subscribe only), the
/// predictor `up` starts by default (`predictor-<predictor.model>`, `predictor-ar2`) and each
/// `predictor-<id>` of --add. The common name is the certificate's name, which access control
/// names; keys are written mode 0600, and an existing key is never overwritten.
#[derive(clap::Args, Debug)]
pub struct CertsArgs {
    /// Directory to write (made if missing). If it already holds a CA (`ca.key`), only the
    /// certificates of --add are made, signed by it; nothing there is touched.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// A name or address the hosts are reached at, besides localhost and 127.0.0.1 (a subject
    /// alternative name of every certificate made now; repeatable), e.g. --host topside.local.
    #[arg(long = "host", value_name = "NAME")]
    hosts: Vec<String>,
    /// Also a certificate for a predictor: `predictor:<id>` (repeatable), e.g.
    /// --add predictor:topside; into an existing DIR as well. A new DIR has the default
    /// predictor's already.
    #[arg(long = "add", value_name = "ROLE:ID")]
    add: Vec<String>,
}

/// Writes `text` to a new file `path` with `mode`; refuses an existing one.
fn write_new(path: &Path, text: &str, mode: u32) -> anyhow::Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(mode)
        .open(path)
        .with_context(|| match path.exists() {
            true => format!(
                "refusing to overwrite {}: remove it first, or write into another --out",
                path.display()
            ),
            false => format!("cannot create {}", path.display()),
        })?;
    f.write_all(text.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))?;
    // The mode asked for, whatever the umask made of it.
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode))
        .with_context(|| format!("cannot set the mode of {}", path.display()))
}

/// Reads a private key file, refusing one that others may read.
pub fn read_key(path: &Path) -> anyhow::Result<String> {
    let meta =
        std::fs::metadata(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mode = meta.permissions().mode() & 0o777;
    anyhow::ensure!(
        mode & 0o077 == 0,
        "{} has mode {mode:o}: a private key must be readable by its owner only (chmod 600 {})",
        path.display(),
        path.display()
    );
    std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
}

fn write_pair(dir: &Path, name: &str, issued: &Issued) -> anyhow::Result<()> {
    let (cert, key) = (
        dir.join(format!("{name}.pem")),
        dir.join(format!("{name}.key")),
    );
    // The key first: an existing key stops before anything is written.
    write_new(&key, &issued.key_pem, 0o600)?;
    write_new(&cert, &issued.cert_pem, 0o644)?;
    println!("wrote {} and {}", cert.display(), key.display());
    Ok(())
}

/// Refuses when any file of `names` is in `dir`, before anything is written: a directory
/// never ends up with a new CA beside keys of an old one, or half of a run.
fn refuse_existing(dir: &Path, names: &[String]) -> anyhow::Result<()> {
    for name in names {
        for file in [format!("{name}.key"), format!("{name}.pem")] {
            let path = dir.join(&file);
            anyhow::ensure!(
                !path.exists(),
                "refusing to overwrite {}: nothing was written (remove it first, or write \
                 into another --out)",
                path.display()
            );
        }
    }
    Ok(())
}

/// Runs `auvms certs`.
pub fn run(a: CertsArgs) -> anyhow::Result<()> {
    let mut ids = Vec::new();
    for add in &a.add {
        match add.split_once(':') {
            Some(("predictor", id)) => {
                predictor_name(id)?;
                ids.push(id.to_string());
            }
            _ => anyhow::bail!(
                "--add {add}: only predictor:<id> can be added (the other roles are made with \
                 the CA: {})",
                base_names().join(", ")
            ),
        }
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot make {}", a.out.display()))?;
    let (ca_pem, ca_key) = (a.out.join("ca.pem"), a.out.join("ca.key"));
    let now = time::OffsetDateTime::now_utc();
    let (ca, names) = if ca_key.exists() {
        let cert = std::fs::read_to_string(&ca_pem)
            .with_context(|| format!("{} has a ca.key but no readable ca.pem", a.out.display()))?;
        let names = predictor_names(ids.iter().map(String::as_str))?;
        (Ca::from_pem(&cert, &read_key(&ca_key)?)?, names)
    } else {
        anyhow::ensure!(
            !ca_pem.exists(),
            "{} has a ca.pem but no ca.key: cannot sign with it",
            a.out.display()
        );
        let names = default_names(&default_predictor_id(), &ids)?;
        refuse_existing(&a.out, &names)?;
        let ca = Ca::new(now)?;
        write_pair(&a.out, "ca", &ca.issued())?;
        (ca, names)
    };
    anyhow::ensure!(
        !names.is_empty(),
        "{} already holds a CA and its certificates: give --add predictor:<id> for more",
        a.out.display()
    );
    refuse_existing(&a.out, &names)?;
    let until = now + time::Duration::days(VALID_DAYS);
    for name in &names {
        let issued = ca.issue(name, &a.hosts, now - time::Duration::days(1), until)?;
        write_pair(&a.out, name, &issued)?;
    }
    Ok(())
}
