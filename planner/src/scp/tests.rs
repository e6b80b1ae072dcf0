//! Tests of the SCP's QP plumbing (`super`).
use super::*;

/// A box-constrained QP in the solve's shape: P with repeated diagonal triplets (summed, as
/// the steering-rate terms are), A with one equality row and bounds, values from `t`.
/// P's triplets, q, the equality rows and the inequality rows.
type Qp = (Vec<(usize, usize, f64)>, Vec<f64>, Rows, Rows);

fn qp(t: f64) -> Qp {
    let n = 6;
    let mut p = Vec::new();
    for i in 0..n {
        p.push((i, i, 1.0 + 0.1 * t * i as f64));
        if i + 1 < n {
            p.push((i, i, 0.5 + t));
            p.push((i + 1, i + 1, 0.5 + t));
            p.push((i, i + 1, -(0.5 + t)));
        }
    }
    let q = (0..n).map(|i| (i as f64 - 2.5) * (1.0 + t)).collect();
    let mut eq = Rows::default();
    eq.row(&[(0, 1.0), (n - 1, 1.0 + t)], 0.3 * t);
    let mut le = Rows::default();
    for i in 0..n {
        le.row(&[(i, 1.0)], 1.0 + t);
        le.row(&[(i, -1.0)], 1.0 - 0.5 * t);
    }
    le.row(&[(1, 1.0), (2, 1.0 - t), (3, 0.0)], 0.2);
    (p, q, eq, le)
}

fn settings() -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        presolve_enable: false,
        max_threads: 1,
        ..DefaultSettings::default()
    }
}

/// The solve's assembly: A's triplets and b, P's upper triangle, the cones.
#[allow(clippy::type_complexity)]
fn assemble(
    t: f64,
) -> (
    (Vec<usize>, Vec<usize>, Vec<f64>),
    Vec<f64>,
    (Vec<usize>, Vec<usize>, Vec<f64>),
    Vec<f64>,
    [SupportedConeT<f64>; 2],
) {
    let (pt, q, eq, le) = qp(t);
    let neq = eq.b.len();
    let mut ri = eq.ri;
    ri.extend(le.ri.iter().map(|r| r + neq));
    let mut ci = eq.ci;
    ci.extend_from_slice(&le.ci);
    let mut v = eq.v;
    v.extend_from_slice(&le.v);
    let mut b = eq.b;
    b.extend_from_slice(&le.b);
    let m = b.len();
    let p = (
        pt.iter().map(|e| e.0.min(e.1)).collect(),
        pt.iter().map(|e| e.0.max(e.1)).collect(),
        pt.iter().map(|e| e.2).collect(),
    );
    let cones = [
        SupportedConeT::ZeroConeT(neq),
        SupportedConeT::NonnegativeConeT(m - neq),
    ];
    ((ri, ci, v), b, p, q, cones)
}

#[test]
fn pattern_values_are_the_triplet_matrix_values_to_the_bit() {
    let ((ri, ci, v), b, (pi, pj, pv), _, _) = assemble(0.37);
    for (rows, cols, vals, m, n) in [(&ri, &ci, &v, b.len(), 6), (&pi, &pj, &pv, 6, 6)] {
        let (mat, pat) = Pattern::build(m, n, rows, cols, vals);
        assert!(pat.matches(rows, cols));
        let other: Vec<f64> = vals.iter().map(|x| 3.0 * x - 0.1).collect();
        let mut out = Vec::new();
        pat.values(&other, &mut out);
        let fresh = CscMatrix::new_from_triplets(m, n, rows.clone(), cols.clone(), other);
        assert_eq!(mat.colptr, fresh.colptr);
        assert_eq!(mat.rowval, fresh.rowval);
        assert_eq!(out, fresh.nzval);
    }
}

#[test]
fn an_ipm_solver_updated_in_place_solves_as_one_built_fresh() {
    // The solve's path with the Ipm backend: built for one subproblem, updated with the
    // next one's values through the pattern; nothing of the first values is kept, so the
    // same iterates to the bit as a solver built for the second one.
    let s = settings();
    let ((ri, ci, v), b, (pi, pj, pv), q, _) = assemble(0.1);
    let (amat, pa) = Pattern::build(b.len(), 6, &ri, &ci, &v);
    let (pmat, pp) = Pattern::build(6, 6, &pi, &pj, &pv);
    let neq = 1;
    let mut updated = QpSolver::new(QpBackend::Ipm, &pmat, &q, &amat, &b, neq, &s).unwrap();
    updated.solve();
    let j1 = updated.obj_val();
    let ((ri2, ci2, v2), b2, (pi2, pj2, pv2), q2, _) = assemble(0.6);
    assert!(pa.matches(&ri2, &ci2) && pp.matches(&pi2, &pj2));
    let (mut av, mut pvals) = (Vec::new(), Vec::new());
    pa.values(&v2, &mut av);
    pp.values(&pv2, &mut pvals);
    assert!(updated.update(&s, &pvals, &q2, &av, &b2));
    updated.solve();
    let (amat2, _) = Pattern::build(b2.len(), 6, &ri2, &ci2, &v2);
    let (pmat2, _) = Pattern::build(6, 6, &pi2, &pj2, &pv2);
    let mut fresh = QpSolver::new(QpBackend::Ipm, &pmat2, &q2, &amat2, &b2, neq, &s).unwrap();
    fresh.solve();
    assert_eq!(updated.status(), SolverStatus::Solved);
    assert_eq!(fresh.status(), SolverStatus::Solved);
    assert_eq!(updated.x(), fresh.x());
    assert_eq!(updated.z(), fresh.z());
    assert_eq!(updated.obj_val(), fresh.obj_val());
    assert_eq!(updated.iterations(), fresh.iterations());
    assert!((j1 - fresh.obj_val()).abs() > 1e-3);
    // And it is the problem Clarabel solves.
    let mut c = QpSolver::new(QpBackend::Clarabel, &pmat2, &q2, &amat2, &b2, neq, &s).unwrap();
    c.solve();
    let (jc, ji) = (c.obj_val(), fresh.obj_val());
    assert!((jc - ji).abs() <= 1e-5 * (1.0 + jc.abs()), "{ji} vs {jc}");
}

#[test]
fn a_solver_updated_in_place_solves_as_one_built_fresh() {
    // Built for one subproblem, updated with the next one's values through the pattern:
    // the same objective and solution as a solver built for the second one (up to the
    // first one's equilibration, which an update keeps).
    let ((ri, ci, v), b, (pi, pj, pv), q, cones) = assemble(0.1);
    let (amat, pa) = Pattern::build(b.len(), 6, &ri, &ci, &v);
    let (pmat, pp) = Pattern::build(6, 6, &pi, &pj, &pv);
    let mut updated = DefaultSolver::new(&pmat, &q, &amat, &b, &cones, settings()).unwrap();
    updated.solve();
    let ((ri2, ci2, v2), b2, (pi2, pj2, pv2), q2, cones2) = assemble(0.6);
    assert!(pa.matches(&ri2, &ci2) && pp.matches(&pi2, &pj2));
    let (mut av, mut pvals) = (Vec::new(), Vec::new());
    pa.values(&v2, &mut av);
    pp.values(&pv2, &mut pvals);
    updated.update_data(&pvals, &q2, &av, &b2).unwrap();
    updated.solve();
    let (amat2, _) = Pattern::build(b2.len(), 6, &ri2, &ci2, &v2);
    let (pmat2, _) = Pattern::build(6, 6, &pi2, &pj2, &pv2);
    let mut fresh = DefaultSolver::new(&pmat2, &q2, &amat2, &b2, &cones2, settings()).unwrap();
    fresh.solve();
    assert_eq!(updated.solution.status, SolverStatus::Solved);
    assert_eq!(fresh.solution.status, SolverStatus::Solved);
    let (ju, jf) = (updated.solution.obj_val, fresh.solution.obj_val);
    assert!((ju - jf).abs() <= 1e-7 * (1.0 + jf.abs()), "{ju} vs {jf}");
    for (a, b) in updated.solution.x.iter().zip(&fresh.solution.x) {
        assert!((a - b).abs() <= 1e-5, "{a} vs {b}");
    }
    // And the first subproblem's solution differs: the update did change the problem.
    let mut first = DefaultSolver::new(&pmat, &q, &amat, &b, &cones, settings()).unwrap();
    first.solve();
    assert!((first.solution.obj_val - jf).abs() > 1e-3);
}
