//! `auvms predictor`: one predictor as a Zenoh process. It takes each step's newest
//! disturbance sample and publishes a forecast of the following steps on its own key,
//! `forecast/<id>`, starting at the step it is for. A resent sample (same step) gets the same
//! forecast again, so that the lockstep loop survives a lost message.

use std::sync::{Arc, Mutex};

use predictor::PredictorSpec;
use protocol::{decode, Disturbance, DropCounter, DropKind, Forecast, Keys, SeqTracker};
use zenoh::Wait;

use crate::node::{control_publisher, drop_message, epoch_ns, ClockKind, Source};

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

struct State {
    pred: Box<dyn predictor::Predictor>,
    src: Source,
    seq: SeqTracker,
    drops: DropCounter,
    buf: Vec<f64>,
    last: Option<Forecast>,
    published: u64,
}

impl State {
    /// The forecast to publish for one disturbance message, if any.
    fn on_sample(&mut self, opts: &PredictorOptions, key: &str, bytes: &[u8]) -> Option<Forecast> {
        let d = match decode::<Disturbance>(bytes) {
            Ok(d) => d,
            Err(e) => {
                drop_message(&mut self.drops, e.kind(), key, &e);
                return None;
            }
        };
        if !self.seq.accept(&d.header) {
            drop_message(
                &mut self.drops,
                DropKind::StaleSequence,
                key,
                &"repeated or old sequence number",
            );
            return None;
        }
        let k = d.header.k;
        match &self.last {
            Some(f) if f.start_step == k => {
                // A resend of the same step: the same forecast again.
                let mut again = f.clone();
                again.header = self.src.header(k, d.header.stamp_ns);
                return Some(again);
            }
            Some(f) if f.start_step > k => return None, // an old step
            _ => {}
        }
        if let (Some(nu), Some(t)) = (d.nu, d.sample_t_secs) {
            if let Err(e) = self.pred.observe(t, &nu) {
                drop_message(&mut self.drops, DropKind::Invalid, key, &e);
            }
        }
        if let Err(e) = self.pred.forecast(opts.steps, &mut self.buf) {
            tracing::error!("forecast failed: {e}");
            return None;
        }
        let stamp = match opts.clock {
            ClockKind::Lockstep => d.header.stamp_ns,
            ClockKind::Realtime => epoch_ns(),
        };
        let f = Forecast {
            header: self.src.header(k, stamp),
            model: opts.spec.to_string(),
            start_step: k,
            dt_secs: opts.dt_secs,
            steps: self
                .buf
                .chunks_exact(6)
                .map(|c| std::array::from_fn(|i| c[i]))
                .collect(),
        };
        self.published += 1;
        self.last = Some(f.clone());
        Some(f)
    }
}

/// Runs until `shutdown`; returns the number of forecasts published. Each sample is handled
/// in the subscriber's callback, on the thread that received it: no hand-off between threads
/// on the control path.
pub async fn run(
    opts: PredictorOptions,
    session: &zenoh::Session,
    keys: &Keys,
    shutdown: impl std::future::Future<Output = ()>,
) -> anyhow::Result<u64> {
    protocol::validate_chunk("--id", &opts.id).map_err(anyhow::Error::msg)?;
    let state = Arc::new(Mutex::new(State {
        pred: opts.spec.build(6, opts.window)?,
        src: Source::new(&opts.id)?,
        seq: SeqTracker::default(),
        drops: DropCounter::default(),
        buf: vec![0.0; opts.steps * 6],
        last: None,
        published: 0,
    }));
    let publisher = Arc::new(control_publisher(session, keys.forecast(&opts.id)).await?);
    let (st, pb, o) = (state.clone(), publisher.clone(), opts.clone());
    let _samples = session
        .declare_subscriber(keys.disturbance())
        .callback(move |sample| {
            let key = sample.key_expr().as_str().to_string();
            let out = match st.lock() {
                Ok(mut s) => s.on_sample(&o, &key, &sample.payload().to_bytes()),
                Err(_) => None,
            };
            if let Some(f) = out {
                if let Err(e) = pb.put(protocol::encode(&f)).wait() {
                    tracing::warn!("publish failed: {e}");
                }
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("subscribe {}: {e}", keys.disturbance()))?;
    let _token = session
        .liveliness()
        .declare_token(keys.alive("predictor", &opts.id))
        .await
        .map_err(|e| anyhow::anyhow!("liveliness token: {e}"))?;
    shutdown.await;
    let published = state.lock().map(|s| s.published).unwrap_or(0);
    Ok(published)
}
