//! A dense dual active-set QP solver after Goldfarb and Idnani, "A numerically stable dual
//! method for solving strictly convex quadratic programs", Math. Programming 27 (1983).
//!
//! It starts from the unconstrained minimum and adds violated constraints one at a time,
//! keeping the dual iterate feasible; the factorisation `J = L^-T Q` and the triangular `R`
//! of the active normals are updated by Givens rotations. Guards learnt from a vetting of an
//! existing implementation: an iteration cap (degenerate problems can cycle), tolerances
//! relative to the problem's scale, zero-width bounds (`c' x >= b` and `-c' x >= -b`), and
//! non-finite input rejected before the solve. Every answer comes with its KKT residuals.

use crate::qp::{DenseQp, KktCertificate, QpOutcome, QpSolver, QpStatus};

/// Tolerances and limits of the active-set solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActiveSetSettings {
    /// Iteration cap (each added or dropped constraint counts one).
    pub max_iterations: u32,
    /// A constraint counts as violated when `c'x - b < -feasibility_tol * (1 + |b|)` in units
    /// of the normalised row.
    pub feasibility_tol: f64,
    /// KKT residual (relative) that a solution must meet to be returned as solved.
    pub kkt_tol: f64,
}

impl Default for ActiveSetSettings {
    fn default() -> Self {
        Self {
            max_iterations: 500,
            feasibility_tol: 1e-11,
            kkt_tol: 1e-7,
        }
    }
}

/// The Goldfarb-Idnani solver with all of its workspace, reused across solves.
#[derive(Debug, Clone)]
pub struct ActiveSetSolver {
    /// Its settings.
    pub settings: ActiveSetSettings,
    n: usize,
    m: usize,
    /// `J`, column-major `n x n`.
    j: Vec<f64>,
    /// `R`, column-major `n x n`, upper triangular in its leading `q x q` block.
    r: Vec<f64>,
    /// Cholesky factor scratch (row-major lower).
    l: Vec<f64>,
    /// Multipliers of the active set plus the one being added.
    u: Vec<f64>,
    active: Vec<usize>,
    is_active: Vec<bool>,
    row_norm: Vec<f64>,
    d: Vec<f64>,
    z: Vec<f64>,
    rv: Vec<f64>,
    /// Multipliers of every constraint at the last solution.
    lambda: Vec<f64>,
    last_certificate: Option<KktCertificate>,
}

impl Default for ActiveSetSolver {
    fn default() -> Self {
        Self::new(ActiveSetSettings::default())
    }
}

impl ActiveSetSolver {
    /// A solver with these settings; workspace grows to the first problem's size.
    pub fn new(settings: ActiveSetSettings) -> Self {
        Self {
            settings,
            n: 0,
            m: 0,
            j: Vec::new(),
            r: Vec::new(),
            l: Vec::new(),
            u: Vec::new(),
            active: Vec::new(),
            is_active: Vec::new(),
            row_norm: Vec::new(),
            d: Vec::new(),
            z: Vec::new(),
            rv: Vec::new(),
            lambda: Vec::new(),
            last_certificate: None,
        }
    }

    /// The multipliers of the last solve (one per constraint, zero when inactive).
    pub fn multipliers(&self) -> &[f64] {
        &self.lambda
    }

    /// The KKT residuals of the last solved problem.
    pub fn certificate(&self) -> Option<KktCertificate> {
        self.last_certificate
    }

    fn resize(&mut self, n: usize, m: usize) {
        if self.n == n && self.m == m {
            return;
        }
        self.n = n;
        self.m = m;
        self.j = vec![0.0; n * n];
        self.r = vec![0.0; n * n];
        self.l = vec![0.0; n * n];
        self.u = vec![0.0; n + 1];
        self.active = Vec::with_capacity(n);
        self.is_active = vec![false; m];
        self.row_norm = vec![0.0; m];
        self.d = vec![0.0; n];
        self.z = vec![0.0; n];
        self.rv = vec![0.0; n];
        self.lambda = vec![0.0; m];
    }

    /// `J = L^-T` from the Cholesky factor of `P`; false if `P` is not positive definite.
    fn factor(&mut self, p: &[f64]) -> bool {
        let n = self.n;
        let l = &mut self.l;
        let mut diag_max: f64 = 0.0;
        for i in 0..n {
            diag_max = diag_max.max(p[i * n + i].abs());
        }
        let pivot_min = diag_max * f64::EPSILON * n as f64;
        for i in 0..n {
            for k in 0..=i {
                let mut s = p[i * n + k];
                for t in 0..k {
                    s -= l[i * n + t] * l[k * n + t];
                }
                if i == k {
                    if s.is_nan() || s <= pivot_min {
                        return false;
                    }
                    l[i * n + i] = s.sqrt();
                } else {
                    l[i * n + k] = s / l[k * n + k];
                }
            }
        }
        // L^-1 by forward substitution, column by column; J = (L^-1)'. Column c of J is row
        // c of L^-1, so with J column-major, J[c*n + i] = Linv[c][i].
        self.j.fill(0.0);
        for c in 0..n {
            // Solve L y = e_c; y is column c of L^-1, i.e. J[i*n + c] = y[i] (row i of J^T..).
            for i in c..n {
                let mut s = if i == c { 1.0 } else { 0.0 };
                for t in c..i {
                    s -= l[i * n + t] * self.j[t * n + c];
                }
                self.j[i * n + c] = s / l[i * n + i];
            }
        }
        // Now j[i*n + c] = Linv[i][c]; as column-major J that is J[c][i] = Linv[i][c], i.e.
        // J = Linv^T. (Column i of J holds row i of Linv.)
        true
    }

    /// `d = J' v`.
    fn j_transpose_times(&mut self, v: &[f64]) {
        let n = self.n;
        for i in 0..n {
            let col = &self.j[i * n..(i + 1) * n];
            self.d[i] = col.iter().zip(v).map(|(a, b)| a * b).sum();
        }
    }

    /// Adds the constraint whose `d = J' n_p` is in `self.d` to the factorisation.
    fn add_constraint(&mut self, q: usize) -> bool {
        let n = self.n;
        for jj in ((q + 1)..n).rev() {
            let (a, b) = (self.d[jj - 1], self.d[jj]);
            if b == 0.0 {
                continue;
            }
            let h = a.hypot(b);
            let (c, s) = (a / h, b / h);
            self.d[jj - 1] = h;
            self.d[jj] = 0.0;
            let (left, right) = self.j.split_at_mut(jj * n);
            let cj1 = &mut left[(jj - 1) * n..];
            let cj = &mut right[..n];
            for i in 0..n {
                let (x1, x2) = (cj1[i], cj[i]);
                cj1[i] = c * x1 + s * x2;
                cj[i] = -s * x1 + c * x2;
            }
        }
        let dnorm: f64 = self.d.iter().map(|v| v.abs()).fold(0.0, f64::max);
        if self.d[q].abs() <= f64::EPSILON * dnorm.max(f64::MIN_POSITIVE) * n as f64 {
            return false;
        }
        for i in 0..=q {
            self.r[q * n + i] = self.d[i];
        }
        true
    }

    /// Drops active constraint `l` (of `q`), restoring `R` to triangular form.
    fn drop_constraint(&mut self, l: usize, q: usize) {
        let n = self.n;
        let idx = self.active[l];
        self.is_active[idx] = false;
        self.active.remove(l);
        // u holds q active multipliers and the one being added at index q.
        for k in l..q {
            self.u[k] = self.u[k + 1];
        }
        for col in l..(q - 1) {
            for row in 0..q {
                self.r[col * n + row] = self.r[(col + 1) * n + row];
            }
        }
        for jj in l..(q - 1) {
            let (a, b) = (self.r[jj * n + jj], self.r[jj * n + jj + 1]);
            if b == 0.0 {
                continue;
            }
            let h = a.hypot(b);
            let (c, s) = (a / h, b / h);
            for col in jj..(q - 1) {
                let (x1, x2) = (self.r[col * n + jj], self.r[col * n + jj + 1]);
                self.r[col * n + jj] = c * x1 + s * x2;
                self.r[col * n + jj + 1] = -s * x1 + c * x2;
            }
            self.r[jj * n + jj + 1] = 0.0;
            let (left, right) = self.j.split_at_mut((jj + 1) * n);
            let cj = &mut left[jj * n..];
            let cj1 = &mut right[..n];
            for i in 0..n {
                let (x1, x2) = (cj[i], cj1[i]);
                cj[i] = c * x1 + s * x2;
                cj1[i] = -s * x1 + c * x2;
            }
        }
    }

    fn run(&mut self, qp: &DenseQp, x: &mut [f64]) -> QpOutcome {
        let (n, m) = (qp.n, qp.m);
        let mut iterations = 0u32;
        let fail = |status, iterations| QpOutcome { status, iterations };
        if !self.factor(&qp.p) {
            return fail(QpStatus::NotConvex, 0);
        }
        // Unconstrained minimum x = -J J' q.
        self.j_transpose_times(&qp.q);
        for (i, xi) in x.iter_mut().enumerate() {
            let mut s = 0.0;
            for k in 0..n {
                s += self.j[k * n + i] * self.d[k];
            }
            *xi = -s;
        }
        for i in 0..m {
            let norm = qp.row(i).iter().map(|v| v * v).sum::<f64>().sqrt();
            self.row_norm[i] = norm;
        }
        self.active.clear();
        self.is_active.fill(false);
        let mut q = 0usize;
        let tiny = 1e3 * f64::EPSILON;
        loop {
            // Step 1: the most violated constraint, in normalised units.
            let mut p_sel = usize::MAX;
            let mut worst = 0.0;
            for i in 0..m {
                if self.is_active[i] || self.row_norm[i] == 0.0 {
                    continue;
                }
                let s = dot(qp.row(i), x) - qp.b[i];
                let norm = self.row_norm[i];
                let tol = self.settings.feasibility_tol * (1.0 + qp.b[i].abs() / norm);
                let v = s / norm;
                if v < -tol && v < worst {
                    worst = v;
                    p_sel = i;
                }
            }
            if p_sel == usize::MAX {
                break;
            }
            let p = p_sel;
            self.u[q] = 0.0;
            // Step 2.
            loop {
                iterations += 1;
                if iterations > self.settings.max_iterations {
                    return fail(QpStatus::MaxIterations, iterations);
                }
                let np = qp.row(p);
                self.j_transpose_times(np);
                // z = J2 d2
                self.z.fill(0.0);
                let mut d2 = 0.0;
                let mut dall = 0.0;
                for k in 0..n {
                    dall += self.d[k] * self.d[k];
                }
                for k in q..n {
                    let dk = self.d[k];
                    d2 += dk * dk;
                    let col = &self.j[k * n..(k + 1) * n];
                    for (zi, ci) in self.z.iter_mut().zip(col) {
                        *zi += ci * dk;
                    }
                }
                // r = R^-1 d1
                for i in (0..q).rev() {
                    let mut s = self.d[i];
                    for k in (i + 1)..q {
                        s -= self.r[k * n + i] * self.rv[k];
                    }
                    self.rv[i] = s / self.r[i * n + i];
                }
                let rmax = self.rv[..q].iter().map(|v| v.abs()).fold(1.0, f64::max);
                let mut t1 = f64::INFINITY;
                let mut l_sel = usize::MAX;
                for k in 0..q {
                    if self.rv[k] > tiny * rmax {
                        let ratio = self.u[k] / self.rv[k];
                        if ratio < t1 {
                            t1 = ratio;
                            l_sel = k;
                        }
                    }
                }
                let full = d2 > (tiny * tiny) * dall;
                let sp = dot(np, x) - qp.b[p];
                let t2 = if full { -sp / d2 } else { f64::INFINITY };
                if !full && l_sel == usize::MAX {
                    return fail(QpStatus::Infeasible, iterations);
                }
                if !full {
                    for k in 0..q {
                        self.u[k] -= t1 * self.rv[k];
                    }
                    self.u[q] += t1;
                    self.drop_constraint(l_sel, q);
                    q -= 1;
                    continue;
                }
                let t = t1.min(t2);
                for (xi, zi) in x.iter_mut().zip(&self.z) {
                    *xi += t * zi;
                }
                for k in 0..q {
                    self.u[k] -= t * self.rv[k];
                }
                self.u[q] += t;
                if t2 <= t1 {
                    if !self.add_constraint(q) {
                        return fail(QpStatus::NumericalError, iterations);
                    }
                    self.active.push(p);
                    self.is_active[p] = true;
                    q += 1;
                    break;
                }
                self.drop_constraint(l_sel, q);
                q -= 1;
            }
        }
        self.lambda.fill(0.0);
        for (k, &i) in self.active.iter().enumerate() {
            self.lambda[i] = self.u[k];
        }
        QpOutcome {
            status: QpStatus::Solved,
            iterations,
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl QpSolver for ActiveSetSolver {
    fn name(&self) -> &'static str {
        "active-set"
    }

    fn solve(&mut self, qp: &DenseQp, x: &mut [f64]) -> QpOutcome {
        self.last_certificate = None;
        let sizes_ok = qp.p.len() == qp.n * qp.n
            && qp.q.len() == qp.n
            && qp.c.len() == qp.m * qp.n
            && qp.b.len() == qp.m
            && x.len() == qp.n
            && qp.n > 0;
        if !sizes_ok || !qp.is_finite() {
            return QpOutcome {
                status: QpStatus::InvalidInput,
                iterations: 0,
            };
        }
        self.resize(qp.n, qp.m);
        let mut out = self.run(qp, x);
        if out.status == QpStatus::Solved {
            let cert = KktCertificate::evaluate(qp, x, &self.lambda);
            self.last_certificate = Some(cert);
            if !cert.holds(self.settings.kkt_tol) || !x.iter().all(|v| v.is_finite()) {
                out.status = QpStatus::NumericalError;
            }
        }
        out
    }
}
