//! `auvms predict`: forecasts of any uniformly sampled CSV series.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use predictor::PredictorSpec;

use crate::lab::predict;

/// Forecast any uniformly sampled CSV series with a predictor (no motion pipeline).
#[derive(Args, Debug)]
pub struct PredictArgs {
    /// Predictor: none, last, arP (ar2, ar3, ...), rlsP (rls16, ...) or mrP (mr6, ...).
    #[arg(long, default_value = "ar2")]
    model: PredictorSpec,
    /// arP: window n in samples; n - p >= p is required.
    #[arg(long, default_value_t = predictor::DEFAULT_WINDOW)]
    window: usize,
    /// rlsP and mrP: forgetting factor lambda in (0, 1].
    #[arg(long, default_value_t = predictor::DEFAULT_FORGETTING, value_name = "LAMBDA")]
    forgetting: f64,
    /// Steps to forecast from every sample.
    #[arg(long, default_value_t = 5)]
    horizon: usize,
    /// Input CSV: a header, first column a uniformly spaced time t in s, then any channels.
    #[arg(long, value_name = "FILE")]
    input: PathBuf,
    /// Output CSV with columns t,step,<channels> ("-" for standard output).
    #[arg(long, value_name = "FILE")]
    output: PathBuf,
}

/// Runs `auvms predict`.
pub fn run(a: PredictArgs) -> anyhow::Result<()> {
    let params = predictor::PredictorParams {
        window: a.window,
        forgetting: a.forgetting,
    };
    (a.model.check_params(&params)).map_err(|e| anyhow::anyhow!("--model {}: {e}", a.model))?;
    let name = a.input.display().to_string();
    let file = std::fs::File::open(&a.input).with_context(|| format!("cannot open {name}"))?;
    let series = predict::read_series(std::io::BufReader::new(file), &name)?;
    let (model, window, horizon) = (a.model, params, a.horizon);
    let rows = if a.output.as_os_str() == "-" {
        predict::write_forecasts(&series, model, window, horizon, std::io::stdout().lock())?
    } else {
        let out = std::fs::File::create(&a.output)
            .with_context(|| format!("cannot create {}", a.output.display()))?;
        predict::write_forecasts(&series, model, window, horizon, out)?
    };
    eprintln!(
        "{} forecast rows ({} x {} channels at dt {} s) -> {}",
        rows,
        a.model,
        series.channels.len(),
        series.dt_secs,
        a.output.display()
    );
    Ok(())
}
