//! Clarabel (an interior-point conic solver) behind the [`QpSolver`] interface: the reference
//! in tests and the planner's fallback. The solver is built once per sparsity pattern and its
//! data updated in place on later solves (`update_P`, `update_q`, `update_b`).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverStatus,
};

use crate::qp::{DenseQp, QpOutcome, QpSolver, QpStatus};

/// Settings of the Clarabel backend.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClarabelSettings {
    /// Interior-point iteration cap.
    pub max_iterations: u32,
    /// Wall-time limit per solve, seconds (a solve that hits it is a counted failure).
    pub time_limit_secs: f64,
    /// Feasibility and gap tolerance.
    pub tolerance: f64,
}

impl Default for ClarabelSettings {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            time_limit_secs: 0.5,
            tolerance: 1e-9,
        }
    }
}

/// The Clarabel backend, reused across solves of one pattern.
pub struct ClarabelSolver {
    /// Its settings.
    pub settings: ClarabelSettings,
    solver: Option<DefaultSolver<f64>>,
    n: usize,
    m: usize,
    /// The constraint rows the solver was built for (to detect a changed pattern).
    rows_built: (Vec<usize>, Vec<usize>, Vec<f64>),
    p_values: Vec<f64>,
    neg_b: Vec<f64>,
    /// Set when the last data update was refused, to rebuild on the next solve.
    stale: bool,
}

impl std::fmt::Debug for ClarabelSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClarabelSolver")
            .field("settings", &self.settings)
            .field("n", &self.n)
            .field("m", &self.m)
            .finish_non_exhaustive()
    }
}

impl Default for ClarabelSolver {
    fn default() -> Self {
        Self::new(ClarabelSettings::default())
    }
}

impl ClarabelSolver {
    /// A backend with these settings.
    pub fn new(settings: ClarabelSettings) -> Self {
        Self {
            settings,
            solver: None,
            n: 0,
            m: 0,
            rows_built: (Vec::new(), Vec::new(), Vec::new()),
            p_values: Vec::new(),
            neg_b: Vec::new(),
            stale: true,
        }
    }

    fn clarabel_settings(&self) -> DefaultSettings<f64> {
        let s = &self.settings;
        let mut b = DefaultSettingsBuilder::default();
        b.verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .max_iter(s.max_iterations)
            .time_limit(s.time_limit_secs)
            .tol_feas(s.tolerance)
            .tol_gap_abs(s.tolerance)
            .tol_gap_rel(s.tolerance);
        b.build().unwrap_or_default()
    }

    /// Upper triangle of P in CSC order.
    fn fill_p_values(&mut self, qp: &DenseQp) {
        let n = qp.n;
        self.p_values.clear();
        for col in 0..n {
            for row in 0..=col {
                self.p_values.push(qp.p[row * n + col]);
            }
        }
        self.neg_b.clear();
        self.neg_b.extend(qp.b.iter().map(|v| -v));
    }

    fn build(&mut self, qp: &DenseQp) -> Result<(), QpStatus> {
        let (n, m) = (qp.n, qp.m);
        self.fill_p_values(qp);
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::new();
        colptr.push(0);
        for col in 0..n {
            for row in 0..=col {
                rowval.push(row);
            }
            colptr.push(rowval.len());
        }
        let p = CscMatrix::new(n, n, colptr, rowval, self.p_values.clone());
        // A = -C (Clarabel: A x + s = b, s >= 0  <=>  C x >= b with b -> -b).
        let mut count = vec![0usize; n + 1];
        for &j in &qp.col_idx {
            count[j + 1] += 1;
        }
        for j in 0..n {
            count[j + 1] += count[j];
        }
        let colptr = count.clone();
        let mut next = count;
        let mut rowval = vec![0usize; qp.col_idx.len()];
        let mut nzval = vec![0.0; qp.col_idx.len()];
        for row in 0..m {
            let (idx, val) = qp.row(row);
            for (&j, &v) in idx.iter().zip(val) {
                rowval[next[j]] = row;
                nzval[next[j]] = -v;
                next[j] += 1;
            }
        }
        let a = CscMatrix::new(m, n, colptr, rowval, nzval);
        let cones = [NonnegativeConeT(m)];
        let solver =
            DefaultSolver::new(&p, &qp.q, &a, &self.neg_b, &cones, self.clarabel_settings())
                .map_err(|_| QpStatus::InvalidInput)?;
        self.solver = Some(solver);
        self.n = n;
        self.m = m;
        self.rows_built = (qp.row_ptr.clone(), qp.col_idx.clone(), qp.val.clone());
        self.stale = false;
        Ok(())
    }

    fn update(&mut self, qp: &DenseQp) -> bool {
        self.fill_p_values(qp);
        let Some(solver) = self.solver.as_mut() else {
            return false;
        };
        solver.update_P(&self.p_values).is_ok()
            && solver.update_q(&qp.q).is_ok()
            && solver.update_b(&self.neg_b).is_ok()
    }
}

fn map_status(s: SolverStatus) -> QpStatus {
    match s {
        SolverStatus::Solved => QpStatus::Solved,
        SolverStatus::AlmostSolved => QpStatus::AlmostSolved,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            QpStatus::Infeasible
        }
        SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => QpStatus::NotConvex,
        SolverStatus::MaxIterations => QpStatus::MaxIterations,
        SolverStatus::MaxTime => QpStatus::MaxTime,
        _ => QpStatus::NumericalError,
    }
}

impl QpSolver for ClarabelSolver {
    fn name(&self) -> &'static str {
        "clarabel"
    }

    fn solve(&mut self, qp: &DenseQp, x: &mut [f64]) -> QpOutcome {
        if !qp.is_consistent(x.len()) || !qp.is_finite() {
            return QpOutcome {
                status: QpStatus::InvalidInput,
                iterations: 0,
            };
        }
        let same_pattern = !self.stale
            && self.n == qp.n
            && self.m == qp.m
            && self.rows_built.0 == qp.row_ptr
            && self.rows_built.1 == qp.col_idx
            && self.rows_built.2 == qp.val;
        if !(same_pattern && self.update(qp)) {
            if let Err(status) = self.build(qp) {
                return QpOutcome {
                    status,
                    iterations: 0,
                };
            }
        }
        let Some(solver) = self.solver.as_mut() else {
            return QpOutcome {
                status: QpStatus::NumericalError,
                iterations: 0,
            };
        };
        solver.solve();
        let sol = &solver.solution;
        let status = map_status(sol.status);
        if status.is_solved() {
            x.copy_from_slice(&sol.x);
        }
        QpOutcome {
            status,
            iterations: sol.iterations,
        }
    }
}
