//! Minimum-norm least squares for small, tall systems by a one-sided Jacobi SVD
//! (Hestenes' method): accurate singular values without forming the normal equations, and the
//! pseudo-inverse solution when the system is rank-deficient.

/// A reusable solver for `min ||X a - y||` with `X` of at most `rows x cols`; all buffers are
/// allocated once, at construction.
#[derive(Debug, Clone)]
pub struct MinNormLstsq {
    rows: usize,
    cols: usize,
    /// Columns of X, column-major, rotated in place into `U * Sigma`.
    x: Vec<f64>,
    /// Right singular vectors, column-major `cols x cols`.
    v: Vec<f64>,
}

/// Relative size below which a singular value is taken as zero (as numpy's `lstsq` rcond,
/// scaled by the larger dimension).
fn rcond(rows: usize, cols: usize) -> f64 {
    f64::EPSILON * rows.max(cols) as f64
}

impl MinNormLstsq {
    /// A solver for systems of exactly `rows` equations in `cols` unknowns.
    pub fn new(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            x: vec![0.0; rows * cols],
            v: vec![0.0; cols * cols],
        }
    }

    /// The design matrix, column-major (`x[c * rows + r]`), to be filled before [`solve`].
    ///
    /// [`solve`]: Self::solve
    pub fn design_mut(&mut self) -> &mut [f64] {
        &mut self.x
    }

    /// Solves for `a` (length `cols`) against `y` (length `rows`); the design matrix is
    /// consumed (overwritten). Returns the numerical rank.
    pub fn solve(&mut self, y: &[f64], a: &mut [f64]) -> usize {
        let (m, n) = (self.rows, self.cols);
        debug_assert_eq!(y.len(), m);
        debug_assert_eq!(a.len(), n);
        self.v.fill(0.0);
        for i in 0..n {
            self.v[i * n + i] = 1.0;
        }
        const MAX_SWEEPS: usize = 60;
        for _ in 0..MAX_SWEEPS {
            let mut rotated = false;
            for j in 0..n {
                for k in (j + 1)..n {
                    let (mut alpha, mut beta, mut gamma) = (0.0, 0.0, 0.0);
                    for r in 0..m {
                        let xj = self.x[j * m + r];
                        let xk = self.x[k * m + r];
                        alpha += xj * xj;
                        beta += xk * xk;
                        gamma += xj * xk;
                    }
                    if gamma == 0.0 || gamma.abs() <= f64::EPSILON * (alpha * beta).sqrt() {
                        continue;
                    }
                    rotated = true;
                    let zeta = (beta - alpha) / (2.0 * gamma);
                    let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
                    let c = 1.0 / (1.0 + t * t).sqrt();
                    let s = c * t;
                    for r in 0..m {
                        let xj = self.x[j * m + r];
                        let xk = self.x[k * m + r];
                        self.x[j * m + r] = c * xj - s * xk;
                        self.x[k * m + r] = s * xj + c * xk;
                    }
                    for r in 0..n {
                        let vj = self.v[j * n + r];
                        let vk = self.v[k * n + r];
                        self.v[j * n + r] = c * vj - s * vk;
                        self.v[k * n + r] = s * vj + c * vk;
                    }
                }
            }
            if !rotated {
                break;
            }
        }
        // Column j of x is now sigma_j u_j.
        let mut sigma_max: f64 = 0.0;
        for j in 0..n {
            let s2: f64 = self.x[j * m..(j + 1) * m].iter().map(|v| v * v).sum();
            sigma_max = sigma_max.max(s2.sqrt());
        }
        a.fill(0.0);
        if sigma_max == 0.0 || !sigma_max.is_finite() {
            return 0;
        }
        let cutoff = rcond(m, n) * sigma_max;
        let mut rank = 0;
        for j in 0..n {
            let col = &self.x[j * m..(j + 1) * m];
            let s2: f64 = col.iter().map(|v| v * v).sum();
            if s2.sqrt() <= cutoff {
                continue;
            }
            rank += 1;
            // (u_j . y) / sigma_j = (x_j . y) / sigma_j^2
            let coef = col.iter().zip(y).map(|(c, yv)| c * yv).sum::<f64>() / s2;
            for (i, ai) in a.iter_mut().enumerate() {
                *ai += coef * self.v[j * n + i];
            }
        }
        rank
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_full_rank_system_exactly() {
        // y = 2 x0 - 3 x1 on 4 rows
        let cols = [[1.0, 2.0, 3.0, 4.0], [1.0, -1.0, 0.5, 2.0]];
        let mut s = MinNormLstsq::new(4, 2);
        for (c, col) in cols.iter().enumerate() {
            s.design_mut()[c * 4..(c + 1) * 4].copy_from_slice(col);
        }
        let y: Vec<f64> = (0..4)
            .map(|r| 2.0 * cols[0][r] - 3.0 * cols[1][r])
            .collect();
        let mut a = [0.0; 2];
        assert_eq!(s.solve(&y, &mut a), 2);
        assert!(
            (a[0] - 2.0).abs() < 1e-12 && (a[1] + 3.0).abs() < 1e-12,
            "{a:?}"
        );
    }

    #[test]
    fn rank_deficient_gives_the_minimum_norm_solution() {
        // Two identical columns: min-norm splits the weight evenly.
        let mut s = MinNormLstsq::new(3, 2);
        s.design_mut()
            .copy_from_slice(&[1.0, 1.0, 1.0, 1.0, 1.0, 1.0]);
        let mut a = [0.0; 2];
        assert_eq!(s.solve(&[2.0, 2.0, 2.0], &mut a), 1);
        assert!(
            (a[0] - 1.0).abs() < 1e-12 && (a[1] - 1.0).abs() < 1e-12,
            "{a:?}"
        );
        // All zero: zero, never NaN.
        s.design_mut().fill(0.0);
        assert_eq!(s.solve(&[0.0; 3], &mut a), 0);
        assert_eq!(a, [0.0, 0.0]);
    }
}
