//! A dense convex QP, the solver interface both backends implement, and the KKT certificate.

/// `min 1/2 x'Px + q'x  subject to  c_i' x >= b_i`: a dense Hessian and sparse constraint
/// rows (compressed rows), since the MPC's rows are bounds and running sums.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseQp {
    /// Number of variables.
    pub n: usize,
    /// Number of inequality constraints.
    pub m: usize,
    /// The Hessian, `n x n`, symmetric, row-major (both triangles filled).
    pub p: Vec<f64>,
    /// The linear cost, length `n`.
    pub q: Vec<f64>,
    /// Row `i` of the constraints holds entries `row_ptr[i]..row_ptr[i + 1]` of
    /// `col_idx` / `val`.
    pub row_ptr: Vec<usize>,
    /// Column of each constraint entry.
    pub col_idx: Vec<usize>,
    /// Value of each constraint entry.
    pub val: Vec<f64>,
    /// Constraint bounds, length `m`.
    pub b: Vec<f64>,
}

impl DenseQp {
    /// A QP with `n` variables, zero cost and no constraints.
    pub fn new(n: usize) -> Self {
        Self {
            n,
            m: 0,
            p: vec![0.0; n * n],
            q: vec![0.0; n],
            row_ptr: vec![0],
            col_idx: Vec::new(),
            val: Vec::new(),
            b: Vec::new(),
        }
    }

    /// Appends the constraint `sum_k c_k x_{idx_k} >= b` from its nonzero entries.
    pub fn push_sparse_row(&mut self, entries: &[(usize, f64)], b: f64) {
        self.push_row(entries.iter().copied(), b);
    }

    /// Appends the constraint `c' x >= b` from a dense row of length `n`.
    pub fn push_dense_row(&mut self, c: &[f64], b: f64) {
        self.push_row(c.iter().copied().enumerate(), b);
    }

    fn push_row(&mut self, entries: impl Iterator<Item = (usize, f64)>, b: f64) {
        for (j, v) in entries.filter(|(_, v)| *v != 0.0) {
            self.col_idx.push(j);
            self.val.push(v);
        }
        self.row_ptr.push(self.col_idx.len());
        self.b.push(b);
        self.m += 1;
    }

    /// Constraint row `i`: its columns and values.
    pub fn row(&self, i: usize) -> (&[usize], &[f64]) {
        let (a, b) = (self.row_ptr[i], self.row_ptr[i + 1]);
        (&self.col_idx[a..b], &self.val[a..b])
    }

    /// `c_i' x`.
    pub fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        let (idx, val) = self.row(i);
        idx.iter().zip(val).map(|(&j, v)| v * x[j]).sum()
    }

    /// The Euclidean norm of row `i`.
    pub fn row_norm(&self, i: usize) -> f64 {
        self.row(i).1.iter().map(|v| v * v).sum::<f64>().sqrt()
    }

    /// Whether the sizes agree with each other and with `x_len`.
    pub fn is_consistent(&self, x_len: usize) -> bool {
        self.n > 0
            && x_len == self.n
            && self.p.len() == self.n * self.n
            && self.q.len() == self.n
            && self.b.len() == self.m
            && self.row_ptr.len() == self.m + 1
            && self.col_idx.len() == self.val.len()
            && self.row_ptr.last().copied() == Some(self.col_idx.len())
            && self.row_ptr.windows(2).all(|w| w[0] <= w[1])
            && self.col_idx.iter().all(|&j| j < self.n)
    }

    /// Whether every number in the problem is finite.
    pub fn is_finite(&self) -> bool {
        self.p
            .iter()
            .chain(&self.q)
            .chain(&self.val)
            .chain(&self.b)
            .all(|v| v.is_finite())
    }

    /// The objective at `x`.
    pub fn objective(&self, x: &[f64]) -> f64 {
        let n = self.n;
        let mut f = 0.0;
        for i in 0..n {
            let pi = &self.p[i * n..(i + 1) * n];
            let px: f64 = pi.iter().zip(x).map(|(a, b)| a * b).sum();
            f += x[i] * (0.5 * px + self.q[i]);
        }
        f
    }

    /// The largest constraint violation at `x` (zero when feasible).
    pub fn max_violation(&self, x: &[f64]) -> f64 {
        (0..self.m)
            .map(|i| (self.b[i] - self.row_dot(i, x)).max(0.0))
            .fold(0.0, f64::max)
    }
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum QpStatus {
    /// Solved to full accuracy.
    Solved,
    /// Solved to reduced accuracy (Clarabel's `AlmostSolved`).
    AlmostSolved,
    /// No point satisfies the constraints.
    Infeasible,
    /// The iteration cap was reached.
    MaxIterations,
    /// The time limit was reached (Clarabel only).
    MaxTime,
    /// The Hessian is not positive definite (active set) or the problem is unbounded.
    NotConvex,
    /// A NaN or infinite number, or mismatched sizes, in the problem.
    InvalidInput,
    /// The solver gave up for numerical reasons, or its answer failed the KKT check.
    NumericalError,
    /// No QP was solved: the step was planned by the recovery law.
    NotRun,
}

impl QpStatus {
    /// Every status.
    pub const ALL: [QpStatus; 9] = [
        QpStatus::Solved,
        QpStatus::AlmostSolved,
        QpStatus::Infeasible,
        QpStatus::MaxIterations,
        QpStatus::MaxTime,
        QpStatus::NotConvex,
        QpStatus::InvalidInput,
        QpStatus::NumericalError,
        QpStatus::NotRun,
    ];

    /// Its one spelling on the wire (`PlannerStatus.primary_status`): the variant's name.
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::Solved => "Solved",
            Self::AlmostSolved => "AlmostSolved",
            Self::Infeasible => "Infeasible",
            Self::MaxIterations => "MaxIterations",
            Self::MaxTime => "MaxTime",
            Self::NotConvex => "NotConvex",
            Self::InvalidInput => "InvalidInput",
            Self::NumericalError => "NumericalError",
            Self::NotRun => "NotRun",
        }
    }

    /// Whether the solution can be used.
    pub fn is_solved(self) -> bool {
        matches!(self, Self::Solved | Self::AlmostSolved)
    }
}

/// The result of one solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpOutcome {
    /// How it ended.
    pub status: QpStatus,
    /// Iterations taken (active-set changes, or interior-point iterations).
    pub iterations: u32,
}

/// A QP solver backend.
pub trait QpSolver {
    /// The backend's name.
    fn name(&self) -> &'static str;

    /// Solves `qp`, writing the solution into `x` (length `qp.n`) when solved. `x` is left
    /// unspecified otherwise.
    fn solve(&mut self, qp: &DenseQp, x: &mut [f64]) -> QpOutcome;
}

/// The residuals of the KKT conditions at a primal-dual pair, each relative to the
/// problem's scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KktCertificate {
    /// `||P x + q - C' lambda||_inf / scale`.
    pub stationarity: f64,
    /// Largest `max(0, b_i - c_i' x)`, relative to `1 + |b_i|`.
    pub primal_infeasibility: f64,
    /// Largest `max(0, -lambda_i)`.
    pub dual_infeasibility: f64,
    /// Largest `|lambda_i (c_i' x - b_i)| / scale`.
    pub complementarity: f64,
}

impl KktCertificate {
    /// Evaluates the KKT residuals of `(x, lambda)` for `qp`.
    pub fn evaluate(qp: &DenseQp, x: &[f64], lambda: &[f64]) -> Self {
        let n = qp.n;
        let mut scale: f64 = 1.0;
        let mut stationarity: f64 = 0.0;
        // grad = P x + q - C' lambda, accumulated over the rows with a multiplier.
        let mut ctl_max: f64 = 0.0;
        let mut grad_buf = [0.0f64; 256];
        let mut grad_vec;
        let grad: &mut [f64] = if n <= grad_buf.len() {
            &mut grad_buf[..n]
        } else {
            grad_vec = vec![0.0; n];
            &mut grad_vec
        };
        for (j, g) in grad.iter_mut().enumerate() {
            let px: f64 = qp.p[j * n..(j + 1) * n]
                .iter()
                .zip(x)
                .map(|(a, b)| a * b)
                .sum();
            scale = scale.max(px.abs()).max(qp.q[j].abs());
            *g = px + qp.q[j];
        }
        for (i, &l) in lambda.iter().enumerate() {
            if l != 0.0 {
                let (idx, val) = qp.row(i);
                for (&j, v) in idx.iter().zip(val) {
                    grad[j] -= v * l;
                    ctl_max = ctl_max.max((v * l).abs());
                }
            }
        }
        scale = scale.max(ctl_max);
        for g in grad.iter() {
            stationarity = stationarity.max(g.abs());
        }
        let mut primal: f64 = 0.0;
        let mut dual: f64 = 0.0;
        let mut comp: f64 = 0.0;
        for i in 0..qp.m {
            let s = qp.row_dot(i, x) - qp.b[i];
            primal = primal.max((-s).max(0.0) / (1.0 + qp.b[i].abs()));
            dual = dual.max((-lambda[i]).max(0.0));
            comp = comp.max((lambda[i] * s).abs());
        }
        Self {
            stationarity: stationarity / scale,
            primal_infeasibility: primal,
            dual_infeasibility: dual / scale,
            complementarity: comp / scale,
        }
    }

    /// Whether every residual is within `tol`.
    pub fn holds(&self, tol: f64) -> bool {
        self.stationarity <= tol
            && self.primal_infeasibility <= tol
            && self.dual_infeasibility <= tol
            && self.complementarity <= tol
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `PlannerStatus.primary_status` on the wire: each status by its name, as recordings and
    /// `up --json` readers have always seen it (it was the `Debug` output before it had a
    /// spelling of its own).
    #[test]
    fn solver_statuses_are_spelt_as_on_the_wire() {
        let spelt = |s: QpStatus| match s {
            QpStatus::Solved => "Solved",
            QpStatus::AlmostSolved => "AlmostSolved",
            QpStatus::Infeasible => "Infeasible",
            QpStatus::MaxIterations => "MaxIterations",
            QpStatus::MaxTime => "MaxTime",
            QpStatus::NotConvex => "NotConvex",
            QpStatus::InvalidInput => "InvalidInput",
            QpStatus::NumericalError => "NumericalError",
            QpStatus::NotRun => "NotRun",
        };
        for s in QpStatus::ALL {
            assert_eq!(s.as_str(), spelt(s));
            assert_eq!(s.as_str(), format!("{s:?}"), "the spelling of before");
        }
        let mut unique: Vec<&str> = QpStatus::ALL.iter().map(|s| s.as_str()).collect();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), QpStatus::ALL.len());
    }
}
