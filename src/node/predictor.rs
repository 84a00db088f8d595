//! `auvms predictor`: one predictor as a Zenoh process. It takes each step's newest
//! disturbance sample and publishes a forecast of the following steps on its own key,
//! `forecast/<id>`, starting at the step it is for. A resent sample (same step) gets the same
//! forecast again, so that the lockstep loop survives a lost message.

use predictor::PredictorSpec;
use protocol::{decode, Disturbance, DropCounter, DropKind, Forecast, Keys, SeqTracker};

use crate::node::{control_publisher, drop_message, epoch_ns, put, ClockKind, Source};

/// Options of a predictor process.
#[derive(Debug, Clone)]
pub struct PredictorOptions {
    /// The model.
    pub spec: PredictorSpec,
    /// AR window, samples.
    pub window: usize,
    /// Steps per forecast (at least the planner's horizon; a few more let a late forecast be
    /// shifted).
    pub steps: usize,
    /// Component id (its forecast key is `forecast/<id>`).
    pub id: String,
    /// Control period, s.
    pub dt_secs: f64,
    /// Which clock (for stamps).
    pub clock: ClockKind,
}

/// Runs until `shutdown`; returns the number of forecasts published.
pub async fn run(
    opts: PredictorOptions,
    session: &zenoh::Session,
    keys: &Keys,
    shutdown: impl std::future::Future<Output = ()>,
) -> anyhow::Result<u64> {
    tokio::pin!(shutdown);
    protocol::validate_chunk("--id", &opts.id).map_err(anyhow::Error::msg)?;
    let mut pred = opts.spec.build(6, opts.window)?;
    let src = Source::new(&opts.id)?;
    let samples = session
        .declare_subscriber(keys.disturbance())
        .await
        .map_err(|e| anyhow::anyhow!("subscribe {}: {e}", keys.disturbance()))?;
    let publisher = control_publisher(session, keys.forecast(&opts.id)).await?;
    let _token = session
        .liveliness()
        .declare_token(keys.alive("predictor", &opts.id))
        .await
        .map_err(|e| anyhow::anyhow!("liveliness token: {e}"))?;
    let mut seq = SeqTracker::default();
    let mut drops = DropCounter::default();
    let mut buf = vec![0.0; opts.steps * 6];
    let mut last: Option<Forecast> = None;
    let mut published = 0u64;
    loop {
        let sample = tokio::select! {
            _ = &mut shutdown => break,
            s = samples.recv_async() => match s { Ok(s) => s, Err(_) => break },
        };
        let key = sample.key_expr().as_str().to_string();
        let d = match decode::<Disturbance>(&sample.payload().to_bytes()) {
            Ok(d) => d,
            Err(e) => {
                drop_message(&mut drops, e.kind(), &key, &e);
                continue;
            }
        };
        if !seq.accept(&d.header) {
            drop_message(
                &mut drops,
                DropKind::StaleSequence,
                &key,
                &"repeated or old sequence number",
            );
            continue;
        }
        let k = d.header.k;
        match &last {
            Some(f) if f.start_step == k => {
                // A resend of the same step: the same forecast again.
                let mut again = f.clone();
                again.header = src.header(k, d.header.stamp_ns);
                put(&publisher, &again).await;
                continue;
            }
            Some(f) if f.start_step > k => continue, // an old step
            _ => {}
        }
        if let (Some(nu), Some(t)) = (d.nu, d.sample_t_secs) {
            if let Err(e) = pred.observe(t, &nu) {
                drop_message(&mut drops, DropKind::Invalid, &key, &e);
            }
        }
        pred.forecast(opts.steps, &mut buf)?;
        let stamp = match opts.clock {
            ClockKind::Lockstep => d.header.stamp_ns,
            ClockKind::Realtime => epoch_ns(),
        };
        let f = Forecast {
            header: src.header(k, stamp),
            model: opts.spec.to_string(),
            start_step: k,
            dt_secs: opts.dt_secs,
            steps: buf
                .chunks_exact(6)
                .map(|c| std::array::from_fn(|i| c[i]))
                .collect(),
        };
        put(&publisher, &f).await;
        published += 1;
        last = Some(f);
    }
    Ok(published)
}
