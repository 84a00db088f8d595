//! The two QP backends against each other and against the KKT conditions, on random,
//! degenerate, badly scaled, infeasible and non-finite problems.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use planner::{ActiveSetSolver, ClarabelSolver, DenseQp, KktCertificate, QpSolver, QpStatus};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random strictly convex QP with a known feasible point; `degenerate` adds repeated rows,
/// zero-width bounds and rows active at the feasible point.
fn random_qp(rng: &mut ChaCha8Rng, degenerate: bool) -> DenseQp {
    let n = rng.random_range(1..=18);
    let m0 = rng.random_range(0..=3 * n);
    let mut rows: Vec<(Vec<f64>, f64)> = Vec::new();
    let x0: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    for _ in 0..m0 {
        let c: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let cx: f64 = c.iter().zip(&x0).map(|(a, b)| a * b).sum();
        let slack = if degenerate && rng.random_bool(0.3) {
            0.0
        } else {
            rng.random_range(0.0..1.0)
        };
        rows.push((c, cx - slack));
    }
    if degenerate && !rows.is_empty() {
        for _ in 0..rng.random_range(1..=3) {
            let k = rng.random_range(0..rows.len());
            let dup = rows[k].clone();
            rows.push(dup);
        }
        // zero-width bound on one variable: x_i >= x0_i and -x_i >= -x0_i
        let i = rng.random_range(0..n);
        let mut e = vec![0.0; n];
        e[i] = 1.0;
        rows.push((e.clone(), x0[i]));
        rows.push((e.iter().map(|v| -v).collect(), -x0[i]));
    }
    let mut qp = DenseQp::new(n);
    let a: Vec<f64> = (0..n * n).map(|_| rng.random_range(-1.0..1.0)).collect();
    for i in 0..n {
        for j in 0..n {
            let mut s = 0.0;
            for k in 0..n {
                s += a[i * n + k] * a[j * n + k];
            }
            qp.p[i * n + j] = s + if i == j { 0.1 } else { 0.0 };
        }
        qp.q[i] = rng.random_range(-5.0..5.0);
    }
    for (c, b) in rows {
        qp.push_dense_row(&c, b);
    }
    qp
}

/// Checks the active-set answer by its certificate and, where Clarabel solves, against
/// Clarabel's. Returns whether Clarabel solved.
fn cross_check(
    qp: &DenseQp,
    gi: &mut ActiveSetSolver,
    cl: &mut ClarabelSolver,
    label: &str,
) -> bool {
    let mut x_gi = vec![0.0; qp.n];
    let mut x_cl = vec![0.0; qp.n];
    let o_gi = gi.solve(qp, &mut x_gi);
    let o_cl = cl.solve(qp, &mut x_cl);
    assert_eq!(
        o_gi.status,
        QpStatus::Solved,
        "{label}: active set {o_gi:?}"
    );
    let cert = gi.certificate().expect("certified");
    assert!(cert.holds(1e-7), "{label}: {cert:?}");
    assert!(
        qp.max_violation(&x_gi) <= 1e-9 * (1.0 + qp.b.iter().fold(0.0f64, |a, b| a.max(b.abs()))),
        "{label}"
    );
    if !o_cl.status.is_solved() {
        return false;
    }
    let (f_gi, f_cl) = (qp.objective(&x_gi), qp.objective(&x_cl));
    let rel = (f_gi - f_cl).abs() / (1.0 + f_gi.abs().max(f_cl.abs()));
    assert!(rel <= 1e-6, "{label}: objectives {f_gi} vs {f_cl}");
    let dx = x_gi
        .iter()
        .zip(&x_cl)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let xs = x_gi.iter().fold(1.0f64, |a, b| a.max(b.abs()));
    assert!(dx <= 1e-5 * xs, "{label}: solutions differ by {dx:e}");
    true
}

#[test]
fn backends_agree_on_random_problems() {
    let mut rng = ChaCha8Rng::seed_from_u64(1983);
    let mut gi = ActiveSetSolver::default();
    let mut cl = ClarabelSolver::default();
    for case in 0..3000 {
        let qp = random_qp(&mut rng, false);
        assert!(
            cross_check(&qp, &mut gi, &mut cl, &format!("random case {case}")),
            "case {case}: clarabel failed"
        );
    }
}

#[test]
fn backends_agree_on_degenerate_problems() {
    let mut rng = ChaCha8Rng::seed_from_u64(27);
    let mut gi = ActiveSetSolver::default();
    let mut cl = ClarabelSolver::default();
    // Degenerate instances (no strict interior) can defeat an interior-point method; the
    // active-set answer is then checked by its KKT certificate alone.
    let cases = 2000;
    let mut compared = 0;
    for case in 0..cases {
        let qp = random_qp(&mut rng, true);
        compared += usize::from(cross_check(
            &qp,
            &mut gi,
            &mut cl,
            &format!("degenerate case {case}"),
        ));
    }
    println!("degenerate: clarabel solved and agreed on {compared} of {cases}");
    assert!(
        compared * 10 >= cases * 9,
        "clarabel solved only {compared} of {cases}"
    );
}

#[test]
fn scaling_the_problem_does_not_change_the_answer() {
    // Absolute tolerances gave false "infeasible" once P was scaled by 1000 in a vetted
    // implementation: scale P and q together by large and small factors.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut gi = ActiveSetSolver::default();
    for case in 0..500 {
        let qp = random_qp(&mut rng, case % 2 == 0);
        let mut x_ref = vec![0.0; qp.n];
        assert_eq!(gi.solve(&qp, &mut x_ref).status, QpStatus::Solved);
        for factor in [1e-3, 1e3, 1e6] {
            let mut scaled = qp.clone();
            scaled.p.iter_mut().for_each(|v| *v *= factor);
            scaled.q.iter_mut().for_each(|v| *v *= factor);
            let mut x = vec![0.0; qp.n];
            let out = gi.solve(&scaled, &mut x);
            assert_eq!(out.status, QpStatus::Solved, "case {case} x{factor}");
            let dx = x
                .iter()
                .zip(&x_ref)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(dx < 1e-6, "case {case} x{factor}: {dx:e}");
        }
    }
}

/// Both backends end a solve of `qp` (from the origin, one after the other) in `status`.
#[track_caller]
fn assert_both_end_in(qp: &DenseQp, status: QpStatus, what: &str) {
    let mut x = vec![0.0; qp.n];
    assert_eq!(
        ActiveSetSolver::default().solve(qp, &mut x).status,
        status,
        "active set: {what}"
    );
    assert_eq!(
        ClarabelSolver::default().solve(qp, &mut x).status,
        status,
        "Clarabel: {what}"
    );
}

#[test]
fn infeasible_problems_are_reported() {
    // x >= 1 and -x >= 0 (x <= 0).
    let mut qp = DenseQp::new(1);
    qp.p[0] = 1.0;
    qp.push_dense_row(&[1.0], 1.0);
    qp.push_dense_row(&[-1.0], 0.0);
    assert_both_end_in(&qp, QpStatus::Infeasible, "x >= 1 and x <= 0");
}

#[test]
fn non_finite_and_non_convex_input_is_rejected_before_the_solve() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let base = random_qp(&mut rng, false);
    for (what, poison) in [("P", 0usize), ("q", 1), ("b", 2)] {
        for bad in [f64::NAN, f64::INFINITY] {
            let mut qp = base.clone();
            match poison {
                0 => qp.p[0] = bad,
                1 => qp.q[0] = bad,
                _ => {
                    if qp.m == 0 {
                        continue;
                    }
                    qp.b[0] = bad
                }
            }
            assert_both_end_in(&qp, QpStatus::InvalidInput, what);
        }
    }
    let mut qp = DenseQp::new(2);
    qp.p.copy_from_slice(&[1.0, 0.0, 0.0, -1.0]);
    let mut x = [0.0; 2];
    assert_eq!(
        ActiveSetSolver::default().solve(&qp, &mut x).status,
        QpStatus::NotConvex
    );
}

#[test]
fn the_iteration_cap_holds() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut gi = ActiveSetSolver::default();
    gi.settings.max_iterations = 1;
    let mut capped = 0;
    for _ in 0..200 {
        let qp = random_qp(&mut rng, true);
        let mut x = vec![0.0; qp.n];
        let out = gi.solve(&qp, &mut x);
        assert!(out.iterations <= 2, "{out:?}");
        if out.status == QpStatus::MaxIterations {
            capped += 1;
        }
    }
    assert!(capped > 0, "some problems need more than one iteration");
}

#[test]
fn the_certificate_rejects_a_wrong_answer() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let qp = random_qp(&mut rng, false);
    let mut gi = ActiveSetSolver::default();
    let mut x = vec![0.0; qp.n];
    assert_eq!(gi.solve(&qp, &mut x).status, QpStatus::Solved);
    let lambda = gi.multipliers().to_vec();
    x[0] += 0.1;
    assert!(!KktCertificate::evaluate(&qp, &x, &lambda).holds(1e-7));
}
