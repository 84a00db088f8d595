//! `auvms predict`: forecasts for any uniformly sampled CSV series, no motion pipeline.

use std::io::{Read, Write};

use predictor::{PredictorParams, PredictorSpec};

/// Errors of the forecast tool; each names the input and, where it applies, the line.
#[derive(Debug, thiserror::Error)]
pub enum PredictError {
    /// A malformed input (1-based line; the header is line 1).
    #[error("{file}:{line}: {message}")]
    Input {
        /// The input's name.
        file: String,
        /// The line.
        line: u64,
        /// What is wrong.
        message: String,
    },
    /// A bad predictor, window or horizon.
    #[error("{0}")]
    Predictor(String),
    /// Writing the output failed.
    #[error("writing the output: {0}")]
    Output(#[from] std::io::Error),
}

/// A series as read: times, channel names and rows.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Channel names (every column after the first).
    pub channels: Vec<String>,
    /// Sample times, s.
    pub t_secs: Vec<f64>,
    /// Rows, one value per channel.
    pub rows: Vec<Vec<f64>>,
    /// Sample period, s.
    pub dt_secs: f64,
}

/// Reads a CSV with a header whose first column is a uniformly spaced time.
pub fn read_series<R: Read>(reader: R, file: &str) -> Result<Series, PredictError> {
    let err = |line: u64, message: String| PredictError::Input {
        file: file.to_string(),
        line,
        message,
    };
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .flexible(true)
        .from_reader(reader);
    let headers = rdr.headers().map_err(|e| err(1, e.to_string()))?.clone();
    if headers.len() < 2 {
        return Err(err(
            1,
            "the header needs a time column and at least one channel (t,a,b,...)".into(),
        ));
    }
    let channels: Vec<String> = headers.iter().skip(1).map(str::to_string).collect();
    let mut s = Series {
        channels,
        t_secs: Vec::new(),
        rows: Vec::new(),
        dt_secs: 0.0,
    };
    let mut record = csv::StringRecord::new();
    let mut lines = Vec::new();
    loop {
        let more = rdr
            .read_record(&mut record)
            .map_err(|e| err(e.position().map_or(0, |p| p.line()), e.to_string()))?;
        if !more {
            break;
        }
        let line = record.position().map_or(0, |p| p.line());
        if record.len() != headers.len() {
            return Err(err(
                line,
                format!(
                    "row has {} fields, the header has {}",
                    record.len(),
                    headers.len()
                ),
            ));
        }
        let mut vals = Vec::with_capacity(record.len());
        for (i, cell) in record.iter().enumerate() {
            let v = cell
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    err(
                        line,
                        format!("column '{}' is '{cell}', not a finite number", &headers[i]),
                    )
                })?;
            vals.push(v);
        }
        s.t_secs.push(vals[0]);
        s.rows.push(vals[1..].to_vec());
        lines.push(line);
    }
    if s.t_secs.len() < 2 {
        return Err(err(
            lines.last().copied().unwrap_or(1),
            "fewer than 2 data rows".into(),
        ));
    }
    let dt = s.t_secs[1] - s.t_secs[0];
    if dt <= 0.0 {
        return Err(err(
            lines[1],
            format!("t does not increase ({} then {})", s.t_secs[0], s.t_secs[1]),
        ));
    }
    for i in 1..s.t_secs.len() {
        let step = s.t_secs[i] - s.t_secs[i - 1];
        if (step - dt).abs() > 1e-6 * dt + 1e-9 {
            return Err(err(
                lines[i],
                format!(
                    "t = {} is {step} s after the previous row; the series must be uniformly \
                     spaced at {dt} s",
                    s.t_secs[i]
                ),
            ));
        }
    }
    s.dt_secs = dt;
    Ok(s)
}

/// Writes `t,step,<channels>` rows: once the predictor has a full window, for every sample
/// time t and step s in 1..=horizon, the forecast made from the window whose newest sample is
/// at t, for the sample at t + s dT. Returns the number of rows written.
pub fn write_forecasts<W: Write>(
    series: &Series,
    spec: PredictorSpec,
    params: PredictorParams,
    horizon: usize,
    out: W,
) -> Result<usize, PredictError> {
    if horizon == 0 {
        return Err(PredictError::Predictor("--horizon must be >= 1".into()));
    }
    let ch = series.channels.len();
    let mut pred = spec
        .build_with(ch, &params)
        .map_err(|e| PredictError::Predictor(e.to_string()))?;
    let ready_after = match spec {
        PredictorSpec::Ar(_) => params.window,
        _ => 1,
    };
    let mut w = std::io::BufWriter::new(out);
    write!(w, "t,step")?;
    for c in &series.channels {
        write!(w, ",{c}")?;
    }
    writeln!(w)?;
    let mut buf = vec![0.0; horizon * ch];
    let mut written = 0;
    for (i, (t, row)) in series.t_secs.iter().zip(&series.rows).enumerate() {
        pred.observe(*t, row)
            .map_err(|e| PredictError::Predictor(e.to_string()))?;
        if i + 1 < ready_after {
            continue;
        }
        pred.forecast(horizon, &mut buf)
            .map_err(|e| PredictError::Predictor(e.to_string()))?;
        for s in 0..horizon {
            write!(w, "{t},{}", s + 1)?;
            for v in &buf[s * ch..(s + 1) * ch] {
                write!(w, ",{v:e}")?;
            }
            writeln!(w)?;
            written += 1;
        }
    }
    w.flush()?;
    Ok(written)
}
