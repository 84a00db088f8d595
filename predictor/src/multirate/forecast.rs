//! What flows out of a fit: one channel's forecast on the control grid from its four
//! estimators, its newest fresh values and where the step lies between measurements. The
//! predictor and [`crate::forecast_from_model`] both run it, which makes them agree bit for bit.

use super::{ESTIMATORS, MAX_NODE};

/// The scratch [`forecast_channel`] needs for order `p`.
pub(crate) const fn node_scratch_len(p: usize) -> usize {
    (MAX_NODE + 2) + (MAX_NODE + p)
}

/// The cubic through nodes at 0, 1, 2, 3 with values `v`, at `x`.
fn cubic(v: [f64; 4], x: f64) -> f64 {
    let (a, b, c, d) = (x, x - 1.0, x - 2.0, x - 3.0);
    -v[0] * b * c * d / 6.0 + v[1] * a * c * d / 2.0 - v[2] * a * b * d / 2.0
        + v[3] * a * b * c / 6.0
}

/// One channel's forecast: `coef` its four estimators (`b_-1, b_0, b_1, b_2`, each `p`),
/// `fresh` its newest `p` fresh values newest first, `run` samples since the newest fresh one,
/// `period` control steps per measurement. Writes channel `c` of `steps` rows of `out`.
/// `nodes` is scratch of [`node_scratch_len`]. Both the predictor and
/// [`crate::forecast_from_model`] run this, which makes them agree bit for bit.
#[allow(clippy::too_many_arguments)]
pub(crate) fn forecast_channel(
    coef: &[f64],
    fresh: &[f64],
    run: u64,
    period: f64,
    c: usize,
    ch: usize,
    steps: usize,
    out: &mut [f64],
    nodes: &mut [f64],
) {
    let p = fresh.len();
    let dot = |b: &[f64], x: &[f64]| b.iter().zip(x).fold(0.0, |acc, (b, x)| acc + b * x);
    // nodes[k + 1] = P_k, k = -1 ..= MAX_NODE; seq: newest first from index MAX_NODE down.
    let (node, seq) = nodes.split_at_mut(MAX_NODE + 2);
    for e in 0..ESTIMATORS {
        node[e] = dot(&coef[e * p..(e + 1) * p], fresh);
    }
    // `seq[MAX_NODE - k ..]` is the sequence newest first after the node k: P_k, ..., P_1, then
    // the fresh values; b_1 on it gives P_{k+1}.
    let base = MAX_NODE;
    seq[base..base + p].copy_from_slice(fresh);
    seq[base - 1] = node[2];
    seq[base - 2] = node[3];
    let mut known = 2usize;
    let b1 = &coef[2 * p..3 * p];
    let period = if period.is_finite() && period >= 1.0 {
        period
    } else {
        1.0
    };
    for s in 1..=steps {
        let tau = (run as f64 + s as f64) / period;
        let w = ((tau.ceil() as i64) - 3).clamp(-1, MAX_NODE as i64 - 3);
        let top = (w + 3) as usize;
        while known < top {
            let k = known + 1;
            let v = dot(b1, &seq[base - known..base - known + p]);
            let v = if v.is_finite() { v } else { node[known + 1] };
            node[k + 1] = v;
            seq[base - k] = v;
            known = k;
        }
        let i0 = (w + 1) as usize;
        let x = (tau - w as f64).min(3.0);
        let mut y = cubic([node[i0], node[i0 + 1], node[i0 + 2], node[i0 + 3]], x);
        if !y.is_finite() {
            y = fresh[0];
        }
        out[(s - 1) * ch + c] = y;
    }
}
