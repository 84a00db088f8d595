//! A dense convex QP, the solver interface both backends implement, and the KKT certificate.

/// `min 1/2 x'Px + q'x  subject to  C x >= b`, dense and row-major.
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
    /// Constraint normals, `m x n` row-major: row `i` is `c_i` in `c_i' x >= b_i`.
    pub c: Vec<f64>,
    /// Constraint bounds, length `m`.
    pub b: Vec<f64>,
}

impl DenseQp {
    /// A zero QP of the given size.
    pub fn zeros(n: usize, m: usize) -> Self {
        Self {
            n,
            m,
            p: vec![0.0; n * n],
            q: vec![0.0; n],
            c: vec![0.0; m * n],
            b: vec![0.0; m],
        }
    }

    /// Constraint row `i`.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.c[i * self.n..(i + 1) * self.n]
    }

    /// Whether every number in the problem is finite.
    pub fn is_finite(&self) -> bool {
        self.p
            .iter()
            .chain(&self.q)
            .chain(&self.c)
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
            .map(|i| {
                let s: f64 = self.row(i).iter().zip(x).map(|(a, b)| a * b).sum::<f64>() - self.b[i];
                (-s).max(0.0)
            })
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
}

impl QpStatus {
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
        for j in 0..n {
            let px: f64 = qp.p[j * n..(j + 1) * n]
                .iter()
                .zip(x)
                .map(|(a, b)| a * b)
                .sum();
            let mut ctl = 0.0;
            for (i, l) in lambda.iter().enumerate() {
                if *l != 0.0 {
                    ctl += qp.c[i * n + j] * l;
                }
            }
            scale = scale.max(px.abs()).max(qp.q[j].abs()).max(ctl.abs());
            stationarity = stationarity.max((px + qp.q[j] - ctl).abs());
        }
        let mut primal: f64 = 0.0;
        let mut dual: f64 = 0.0;
        let mut comp: f64 = 0.0;
        for i in 0..qp.m {
            let s: f64 = qp.row(i).iter().zip(x).map(|(a, b)| a * b).sum::<f64>() - qp.b[i];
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
