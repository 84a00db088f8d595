//! Opening a session, the component runtime, the parent-death and shutdown signals.

use std::time::Duration;

use anyhow::{bail, Context};

/// A short pause used while waiting for peers.
pub const POLL: Duration = Duration::from_millis(20);

/// Opens a Zenoh session, with an error that says what to do when a port is taken.
pub async fn open_session(
    cfg: zenoh::Config,
    listen_flag_hint: bool,
) -> anyhow::Result<zenoh::Session> {
    match zenoh::open(cfg).await {
        Ok(s) => Ok(s),
        Err(e) => {
            let text = e.to_string();
            if listen_flag_hint && (text.contains("in use") || text.contains("AddrInUse")) {
                bail!(
                    "cannot listen: {text}. Another auvms (or Zenoh router) already uses that \
                     port: pass --listen tcp/127.0.0.1:<free port> to start a separate system, or \
                     --connect <endpoint> to join the running one"
                );
            }
            Err(anyhow::anyhow!("cannot open the Zenoh session: {text}"))
        }
    }
}

/// Zenoh's runtimes as a component runs them: one rx worker thread, which also runs the
/// acceptor's and the connector's runtimes. A link's socket is registered with the reactor of
/// the runtime that accepted or connected it, while its read task runs on the rx runtime: as
/// separate runtimes every received batch woke two threads (the reactor's, then rx's), as one
/// it wakes one. The tx runtime stays apart: a publisher that blocks on a full queue (blocking
/// congestion control) in a subscriber's callback must not block the task that drains it.
pub const ZENOH_RUNTIME: &str =
    "(rx: (worker_threads: 1), acc: (handover: rx), net: (handover: rx))";

/// Sets Zenoh's runtimes to [`ZENOH_RUNTIME`] (fewer threads and thread wake-ups on these
/// 2-core machines), unless the user set ZENOH_RUNTIME. Call before any session opens.
pub fn cap_zenoh_threads() {
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        // Before any thread is spawned (first thing in main).
        std::env::set_var("ZENOH_RUNTIME", ZENOH_RUNTIME);
    }
}

/// The tokio runtime of a component: one worker thread.
pub fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("cannot start the async runtime")
}

/// Runs `f` to completion on a component runtime.
pub fn block_on<T>(f: impl std::future::Future<Output = anyhow::Result<T>>) -> anyhow::Result<T> {
    runtime()?.block_on(f)
}

/// Ends this process when its parent dies (Linux `PR_SET_PDEATHSIG`), for components that
/// `auvms up` spawned.
pub fn die_with_parent(parent_pid: u32) {
    #[cfg(target_os = "linux")]
    // SAFETY: prctl(PR_SET_PDEATHSIG) takes a signal number and changes only this process's
    // own parent-death signal; getppid has no preconditions.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
        if libc::getppid() as u32 != parent_pid {
            // The parent died before the prctl took effect.
            libc::_exit(0);
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = parent_pid;
}

/// A shutdown signal: resolves on SIGINT or SIGTERM.
pub async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        let mut term = match signal(SignalKind::terminate()) {
            Ok(s) => s,
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
                return;
            }
        };
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// The start-up sequence of every component: opens the session the flags describe on a
/// component runtime, runs `f` on it, and closes it however `f` ends.
pub fn with_session<T, F, Fut>(net: &crate::CommonArgs, f: F) -> anyhow::Result<T>
where
    F: FnOnce(zenoh::Session) -> Fut,
    Fut: std::future::Future<Output = anyhow::Result<T>>,
{
    let cfg = net.zenoh_config()?;
    let listens = net.listens();
    block_on(async move {
        let session = open_session(cfg, listens).await?;
        let result = f(session.clone()).await;
        let _ = session.close().await;
        result
    })
}
