//! `auvms predictor`: one predictor as a Zenoh process (feature `node`). It takes each step's
//! newest disturbance sample and publishes a forecast of the following steps on its own key,
//! `forecast/<id>`, starting at the step it is for. A resent sample (same step) gets the same
//! forecast again, so that the lockstep loop survives a lost message. A forecast of a fitted
//! linear model (the AR family) carries that model ([`protocol::LinearRecursion`]).

use std::sync::{Arc, Mutex};

use node_kit::{control_publisher, publish, Clock, ClockKind, Inbox, Source};
use protocol::{Disturbance, DropKind, Forecast, Keys, LinearRecursion};

use crate::{LinearModel, Predictor, PredictorSpec};

/// Options of a predictor process: the predictor's own configuration.
#[derive(Debug, Clone)]
pub struct PredictorNodeOptions {
    /// The model.
    pub spec: PredictorSpec,
    /// Window and forgetting factor.
    pub params: crate::PredictorParams,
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
    pred: Box<dyn Predictor>,
    src: Source,
    inbox: Inbox<1>,
    clock: Clock,
    buf: Vec<f64>,
    /// The fitted model, reused from forecast to forecast.
    model: LinearModel,
    last: Option<Forecast>,
    published: u64,
    /// Whether the predictor forecast from a fitted model at the last sample (logged on change).
    fitted: bool,
}

impl State {
    /// The forecast to publish for one disturbance message, if any.
    fn on_sample(
        &mut self,
        opts: &PredictorNodeOptions,
        key: &str,
        bytes: &[u8],
    ) -> Option<Forecast> {
        let d = self.inbox.take::<Disturbance>(0, key, bytes)?;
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
                self.inbox.drop(DropKind::Invalid, key, &e);
            }
        }
        if self.pred.is_fitted() != self.fitted {
            self.fitted = self.pred.is_fitted();
            match self.fitted {
                true => {
                    tracing::info!(model = %opts.spec, step = k, "forecasting from the fitted model")
                }
                false => {
                    tracing::info!(model = %opts.spec, step = k, "not fitted: forecasting last value")
                }
            }
        }
        if let Err(e) = self.pred.forecast(opts.steps, &mut self.buf) {
            tracing::error!("forecast failed: {e}");
            return None;
        }
        // The model goes with the forecast, so that a planner that gets it late can run it on
        // its own newest samples instead of shifting it.
        let recursion = match d.sample_step {
            Some(fit_step) if self.pred.model_into(&mut self.model) => {
                u32::try_from(self.model.order)
                    .ok()
                    .filter(|p| *p <= protocol::MAX_RECURSION_ORDER)
                    .map(|order| LinearRecursion {
                        order,
                        coefficients: self.model.coefficients.clone(),
                        fit_step,
                        periods_steps: self
                            .model
                            .is_multi_rate()
                            .then(|| self.model.periods_steps.clone()),
                    })
            }
            _ => None,
        };
        let f = Forecast {
            header: self
                .src
                .header(k, self.clock.answer_stamp(d.header.stamp_ns)),
            model: opts.spec.to_string(),
            start_step: k,
            dt_secs: opts.dt_secs,
            steps: (self.buf.chunks_exact(6))
                .map(|c| std::array::from_fn(|i| c[i]))
                .collect(),
            recursion,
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
    opts: PredictorNodeOptions,
    session: &zenoh::Session,
    keys: &Keys,
    shutdown: impl std::future::Future<Output = ()>,
) -> anyhow::Result<u64> {
    protocol::validate_chunk("--id", &opts.id).map_err(anyhow::Error::msg)?;
    let src = Source::new(&opts.id)?;
    let token_key = src.token_key(keys, protocol::Component::Predictor.as_str());
    let state = Arc::new(Mutex::new(State {
        pred: opts.spec.build_with(6, &opts.params)?,
        src,
        inbox: Inbox::default(),
        clock: Clock::start(opts.clock, opts.dt_secs),
        buf: vec![0.0; opts.steps * 6],
        model: LinearModel::default(),
        last: None,
        published: 0,
        fitted: false,
    }));
    let publisher = control_publisher(session, keys.forecast(&opts.id)).await?;
    let (st, o) = (state.clone(), opts.clone());
    let _samples = session
        .declare_subscriber(keys.disturbance())
        .callback(move |sample| {
            let key = sample.key_expr().as_str();
            let bytes = sample.payload().to_bytes();
            let out = st
                .lock()
                .ok()
                .and_then(|mut s| s.on_sample(&o, key, &bytes));
            if let Some(f) = out {
                publish(&publisher, &f);
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("subscribe {}: {e}", keys.disturbance()))?;
    let _token = session
        .liveliness()
        .declare_token(token_key)
        .await
        .map_err(|e| anyhow::anyhow!("liveliness token: {e}"))?;
    shutdown.await;
    let published = state.lock().map(|s| s.published).unwrap_or(0);
    Ok(published)
}
