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
    /// `J = L^-T Q`, row-major `n x n`.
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
    /// `J` is stored row-major: `j[r * n + c]`.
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
                let dot: f64 = l[i * n..i * n + k]
                    .iter()
                    .zip(&l[k * n..k * n + k])
                    .map(|(a, b)| a * b)
                    .sum();
                let s = p[i * n + k] - dot;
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
        // Column c of L^-1 by forward substitution, stored as row c of J = (L^-1)'.
        self.j.fill(0.0);
        for c in 0..n {
            self.j[c * n + c] = 1.0 / l[c * n + c];
            for i in (c + 1)..n {
                let dot: f64 = l[i * n + c..i * n + i]
                    .iter()
                    .zip(&self.j[c * n + c..c * n + i])
                    .map(|(a, b)| a * b)
                    .sum();
                self.j[c * n + i] = -dot / l[i * n + i];
            }
        }
        true
    }

    /// `d = J' c_p` for constraint row `p` (sparse).
    fn j_transpose_row(&mut self, qp: &DenseQp, p: usize) {
        let n = self.n;
        self.d.fill(0.0);
        let (idx, val) = qp.row(p);
        for (&r, &v) in idx.iter().zip(val) {
            let jr = &self.j[r * n..(r + 1) * n];
            for (d, a) in self.d.iter_mut().zip(jr) {
                *d += v * a;
            }
        }
    }

    /// Rotates columns `a` and `b` of `J`: `(J_a, J_b) <- (c J_a + s J_b, -s J_a + c J_b)`.
    fn rotate_j_columns(&mut self, a: usize, b: usize, c: f64, s: f64) {
        let n = self.n;
        for row in self.j.chunks_exact_mut(n) {
            let (x1, x2) = (row[a], row[b]);
            row[a] = c * x1 + s * x2;
            row[b] = -s * x1 + c * x2;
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
            self.rotate_j_columns(jj - 1, jj, c, s);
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
            self.rotate_j_columns(jj, jj + 1, c, s);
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
        self.d.fill(0.0);
        for r in 0..n {
            let qr = qp.q[r];
            let jr = &self.j[r * n..(r + 1) * n];
            for (d, a) in self.d.iter_mut().zip(jr) {
                *d += qr * a;
            }
        }
        for (r, xi) in x.iter_mut().enumerate() {
            let jr = &self.j[r * n..(r + 1) * n];
            *xi = -jr.iter().zip(&self.d).map(|(a, b)| a * b).sum::<f64>();
        }
        for i in 0..m {
            self.row_norm[i] = qp.row_norm(i);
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
                let s = qp.row_dot(i, x) - qp.b[i];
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
                self.j_transpose_row(qp, p);
                // z = J2 d2
                let dall: f64 = self.d.iter().map(|v| v * v).sum();
                let d2: f64 = self.d[q..].iter().map(|v| v * v).sum();
                for (r, zr) in self.z.iter_mut().enumerate() {
                    let jr = &self.j[r * n + q..(r + 1) * n];
                    *zr = jr.iter().zip(&self.d[q..]).map(|(a, b)| a * b).sum();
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
                let sp = qp.row_dot(p, x) - qp.b[p];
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

impl QpSolver for ActiveSetSolver {
    fn name(&self) -> &'static str {
        "active-set"
    }

    fn solve(&mut self, qp: &DenseQp, x: &mut [f64]) -> QpOutcome {
        self.last_certificate = None;
        if !qp.is_consistent(x.len()) || !qp.is_finite() {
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
