//! The checks of `up`'s flags that need nothing but the flags: each error names the flag and
//! what to give instead.

use std::net::SocketAddr;

use anyhow::bail;

use super::{PredictorLaunch, SessionPredictor};

/// The session's predictors, in the order the planner takes them: the first predictor flag
/// given (`remote_first`: a `--remote-predictor`) first; `default` when none is given. Every
/// id is checked, and must be given once.
pub fn session_predictors(
    local: &[PredictorLaunch],
    remote: &[String],
    remote_first: bool,
    default: predictor::PredictorSpec,
) -> anyhow::Result<Vec<SessionPredictor>> {
    for id in remote {
        protocol::validate_chunk("--remote-predictor", id).map_err(anyhow::Error::msg)?;
    }
    let local = local.iter().cloned().map(SessionPredictor::Local);
    let remote = remote.iter().cloned().map(SessionPredictor::Remote);
    let mut predictors: Vec<SessionPredictor> = if remote_first {
        remote.chain(local).collect()
    } else {
        local.chain(remote).collect()
    };
    if predictors.is_empty() {
        predictors.push(SessionPredictor::Local(PredictorLaunch {
            spec: default,
            id: default.to_string(),
        }));
    }
    let mut ids = std::collections::BTreeSet::new();
    if let Some(dup) = predictors.iter().find(|p| !ids.insert(p.id().to_string())) {
        bail!(
            "predictor id '{}' is given twice: give each predictor its own id (SPEC:ID)",
            dup.id()
        );
    }
    Ok(predictors)
}

/// `--wait SECS`: a number of seconds, 0 or more.
pub fn check_wait(wait_secs: f64) -> anyhow::Result<()> {
    if !(wait_secs.is_finite() && wait_secs >= 0.0) {
        bail!("--wait {wait_secs}: give a number of seconds, 0 or more");
    }
    Ok(())
}

/// `--foxglove ADDR`: a port the viewer can connect to; the warning to give when it listens
/// beyond loopback.
pub fn check_foxglove(addr: Option<SocketAddr>) -> anyhow::Result<Option<String>> {
    let Some(addr) = addr else {
        return Ok(None);
    };
    if addr.port() == 0 {
        bail!(
            "--foxglove {addr}: give the port the viewer is to connect to (port 0 is only \
             for `auvms view`, which prints the port it took)"
        );
    }
    Ok((!addr.ip().is_loopback()).then(|| {
        format!(
            "warning: the live view listens on {addr} without authentication: anyone who \
             reaches it sees the run"
        )
    }))
}

/// `--cert` of `up`: only `router`.
pub fn check_up_cert(cert: Option<&str>) -> anyhow::Result<()> {
    if let Some(cert) = cert.filter(|c| *c != "router") {
        bail!(
            "--cert {cert}: up's own session forwards for its components and for every client \
             connected to it, and the access control takes forwarded messages only from the \
             router certificate: leave --cert out (up uses `router`)"
        );
    }
    Ok(())
}

/// The robot id of a secure `up`: never a replay sandbox's.
pub fn check_secure_robot(robot: &str) -> anyhow::Result<()> {
    if robot.ends_with(protocol::acl::SANDBOX_SUFFIX) {
        bail!(
            "--robot {robot}: a robot id ending in {} names the replay sandbox of another \
             robot, which every certificate of the tether may write: a secure up runs the live \
             arm under its own id (a predictor or a recorder may still work in the sandbox)",
            protocol::acl::SANDBOX_SUFFIX
        );
    }
    Ok(())
}
