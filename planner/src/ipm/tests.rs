//! Tests of the interior-point QP solver (`super`).
use super::*;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SupportedConeT};

/// xorshift64*: reproducible test data without a dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn int(&mut self, k: usize) -> usize {
        ((self.next() * k as f64) as usize).min(k - 1)
    }
}

/// A QP (P upper, q, A, b, neq) of the planner's shape: `n` variables, the last one
/// (`h`) in every equality row and many inequality rows; P diagonal on a part of the
/// variables with a few couplings (singular: the others are linear); equality rows with
/// 3–8 non-zeros, inequality rows with 1–5, feasible at a random point with about a
/// third of the inequalities active there; a box on every variable keeps it bounded.
type Qp = (CscMatrix<f64>, Vec<f64>, CscMatrix<f64>, Vec<f64>, usize);

fn random_qp(seed: u64, n: usize, neq: usize, nin: usize) -> Qp {
    let mut r = Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1);
    let h = n - 1;
    let x0: Vec<f64> = (0..n).map(|_| 2.0 * r.next() - 1.0).collect();
    let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..n {
        if r.next() < 0.4 {
            pi.push(i);
            pj.push(i);
            pv.push(0.1 + 3.0 * r.next());
            if i + 1 < n && r.next() < 0.5 {
                // A coupling kept positive semidefinite: c (x_i − x_{i+1})².
                let c = r.next();
                pi.extend([i, i + 1, i]);
                pj.extend([i, i + 1, i + 1]);
                pv.extend([c, c, -c]);
            }
        }
    }
    let q: Vec<f64> = (0..n).map(|_| 4.0 * r.next() - 2.0).collect();
    let (mut ri, mut ci, mut av, mut b) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut push_row = |cols: &[usize], r: &mut Rng, slack: Option<f64>| {
        let row = b.len();
        let mut ax = 0.0;
        for &c in cols {
            let v = 2.0 * r.next() - 1.0;
            ri.push(row);
            ci.push(c);
            av.push(v);
            ax += v * x0[c];
        }
        b.push(ax + slack.unwrap_or(0.0));
    };
    for _ in 0..neq {
        let k = 2 + r.int(7);
        let mut cols: Vec<usize> = (0..k).map(|_| r.int(n - 1)).collect();
        cols.push(h);
        cols.sort_unstable();
        cols.dedup();
        push_row(&cols, &mut r, None);
    }
    for _ in 0..nin {
        let k = 1 + r.int(5);
        let mut cols: Vec<usize> = (0..k).map(|_| r.int(n)).collect();
        if k > 1 && r.next() < 0.5 {
            cols[0] = h;
        }
        cols.sort_unstable();
        cols.dedup();
        let slack = if r.next() < 0.33 { 0.0 } else { r.next() };
        push_row(&cols, &mut r, Some(slack));
    }
    for i in 0..n {
        for sign in [1.0, -1.0] {
            let row = b.len();
            ri.push(row);
            ci.push(i);
            av.push(sign);
            b.push(5.0 - sign * x0[i] + 5.0 * r.next() + sign * x0[i]);
        }
    }
    let m = b.len();
    let p = CscMatrix::new_from_triplets(n, n, pi, pj, pv);
    let a = CscMatrix::new_from_triplets(m, n, ri, ci, av);
    (p, q, a, b, neq)
}

fn clarabel(qp: &Qp, tol: f64) -> DefaultSolver<f64> {
    let (p, q, a, b, neq) = qp;
    let cones = [
        SupportedConeT::ZeroConeT(*neq),
        SupportedConeT::NonnegativeConeT(b.len() - neq),
    ];
    let settings = DefaultSettings {
        verbose: false,
        max_iter: 60,
        tol_gap_abs: tol,
        tol_gap_rel: tol,
        tol_feas: tol / 10.0,
        max_threads: 1,
        presolve_enable: false,
        iterative_refinement_enable: false,
        ..DefaultSettings::default()
    };
    let mut s = DefaultSolver::new(p, q, a, b, &cones, settings).unwrap();
    s.solve();
    s
}

fn ipm(qp: &Qp, tol: f64) -> IpmSolver {
    ipm_refined(qp, tol, 0)
}

fn ipm_refined(qp: &Qp, tol: f64, refine_steps: u32) -> IpmSolver {
    let (p, q, a, b, neq) = qp;
    let settings = IpmSettings {
        tol_gap_abs: tol,
        tol_gap_rel: tol,
        tol_feas: tol / 10.0,
        max_iter: 60,
        refine_steps,
        ..IpmSettings::default()
    };
    let mut s = IpmSolver::new(p, q, a, b, *neq, settings).unwrap();
    s.solve();
    s
}

/// `‖A_E x − b_E‖∞`, the largest inequality violation `max(A_I x − b_I)⁺`, and
/// `‖P x + q + Aᵀ z‖∞`.
fn residuals(qp: &Qp, x: &[f64], z: &[f64]) -> (f64, f64, f64) {
    let (p, q, a, b, neq) = qp;
    let mut ax = vec![0.0; b.len()];
    mul(a, x, &mut ax);
    let eq = (0..*neq).fold(0.0f64, |m, i| m.max((ax[i] - b[i]).abs()));
    let ineq = (*neq..b.len()).fold(0.0f64, |m, i| m.max(ax[i] - b[i]));
    let mut g = vec![0.0; q.len()];
    sym_mul(p, x, &mut g);
    for i in 0..q.len() {
        g[i] += q[i];
    }
    add_tmul(a, z, &mut g);
    (eq, ineq, norm_inf(&g))
}

#[test]
fn random_planner_shaped_qps_match_clarabel() {
    // The planner's tolerances (gap 1e-4, feasibility 1e-5) and tight ones.
    // Default (no iterative refinement), and with two refinement steps.
    for &(tol, refine) in &[(1e-4, 0), (1e-8, 0), (1e-8, 2)] {
        let mut iters = (0, 0);
        let mut worst = (0.0f64, 0.0f64);
        for seed in 0..20u64 {
            let (n, neq) = (100 + 5 * seed as usize, 50 + 2 * seed as usize);
            let qp = random_qp(seed, n, neq, 120 + 4 * seed as usize);
            let c = clarabel(&qp, tol);
            let s = ipm_refined(&qp, tol, refine);
            assert_eq!(c.solution.status, SolverStatus::Solved, "seed {seed}");
            assert_eq!(s.solution.status, SolverStatus::Solved, "seed {seed}");
            iters.0 += c.solution.iterations;
            iters.1 += s.solution.iterations;
            let (jc, js) = (c.solution.obj_val, s.solution.obj_val);
            let rel = (jc - js).abs() / (1.0 + jc.abs());
            let jt = clarabel(&qp, 1e-10).solution.obj_val;
            let rel_t = (js - jt).abs() / (1.0 + jt.abs());
            worst = (worst.0.max(rel), worst.1.max(rel_t));
            // Within the gap tolerance both stop up to about 2e-5 (relative) from the
            // optimum, in either direction: compare with Clarabel at the same tolerance,
            // and with the optimum (Clarabel at 1e-10).
            let (lim, lim_t) = if tol > 1e-6 {
                (1e-4, 5e-5)
            } else {
                (1e-7, 1e-7)
            };
            assert!(
                rel <= lim && rel_t <= lim_t,
                "seed {seed} tol {tol}: {js} vs clarabel {jc} ({rel:.1e}), optimum {jt}"
            );
            let (eq, ineq, dual) = residuals(&qp, &s.solution.x, &s.solution.z);
            let scale = 1.0 + norm_inf(&qp.3) + norm_inf(&s.solution.x);
            let feas = tol / 10.0 * scale;
            assert!(
                eq <= feas && ineq <= feas,
                "seed {seed}: {eq:.1e} {ineq:.1e}"
            );
            assert!(
                dual <= tol / 10.0 * (1.0 + norm_inf(&qp.1) + norm_inf(&s.solution.z) + scale),
                "seed {seed}: dual {dual:.1e}"
            );
        }
        println!(
            "tol {tol:.0e}, refinement {refine}: interior-point iterations over 20 QPs: clarabel {} ipm {}; \
             largest relative objective difference to clarabel {:.1e}, to the optimum {:.1e}",
            iters.0, iters.1, worst.0, worst.1
        );
    }
}

#[test]
fn duals_have_clarabels_sign_convention() {
    // Random problems: both satisfy P x + q + Aᵀ z = 0 with z ≥ 0 on the inequality rows
    // (their duals need not be unique).
    let qp = random_qp(7, 40, 10, 60);
    let c = clarabel(&qp, 1e-9);
    let s = ipm(&qp, 1e-9);
    assert_eq!(s.solution.status, SolverStatus::Solved);
    for sol in [
        (&c.solution.x, &c.solution.z),
        (&s.solution.x, &s.solution.z),
    ] {
        let (_, _, dual) = residuals(&qp, sol.0, sol.1);
        assert!(dual < 1e-6, "{dual:.1e}");
        assert!(sol.1[qp.4..].iter().all(|&z| z >= -1e-9));
    }
    // A small problem with unique duals: minimise Σ (i+1) x_i² / 2 − (i+1) x_i subject to
    // x_0 + 2 x_5 = 0.3, x_i ≤ 0.5, x_1 + x_2 ≤ 0.6: the same duals row by row.
    let n = 6;
    let p = CscMatrix::new_from_triplets(
        n,
        n,
        (0..n).collect(),
        (0..n).collect(),
        (0..n).map(|i| (i + 1) as f64).collect(),
    );
    let q: Vec<f64> = (0..n).map(|i| -((i + 1) as f64)).collect();
    let (mut ri, mut ci, mut av) = (vec![0, 0], vec![0, 5], vec![1.0, 2.0]);
    let mut b = vec![0.3];
    for i in 0..n {
        ri.push(1 + i);
        ci.push(i);
        av.push(1.0);
        b.push(0.5);
    }
    ri.extend([n + 1, n + 1]);
    ci.extend([1, 2]);
    av.extend([1.0, 1.0]);
    b.push(0.6);
    let a = CscMatrix::new_from_triplets(b.len(), n, ri, ci, av);
    let small = (p, q, a, b, 1);
    let c = clarabel(&small, 1e-10);
    let s = ipm(&small, 1e-10);
    let mut active = 0;
    for (i, (zc, zs)) in c.solution.z.iter().zip(&s.solution.z).enumerate() {
        assert!(
            (zc - zs).abs() <= 1e-6 * (1.0 + zc.abs()),
            "row {i}: {zs} vs {zc}"
        );
        if *zc > 1e-3 {
            active += 1;
        }
    }
    assert!(
        c.solution.z[0].abs() > 1e-3 && active >= 3,
        "{:?}",
        c.solution.z
    );
}

#[test]
fn an_infeasible_problem_is_not_reported_solved() {
    // x_0 + x_1 = 0, x_0 ≤ −1, −x_0 ≤ −1 (x_0 ≥ 1): no infeasibility certificate, but the
    // status must not be Solved (the SCP treats anything else as a failed subproblem).
    let p = CscMatrix::new_from_triplets(2, 2, vec![0, 1], vec![0, 1], vec![1.0, 1.0]);
    let a = CscMatrix::new_from_triplets(
        3,
        2,
        vec![0, 0, 1, 2],
        vec![0, 1, 0, 0],
        vec![1.0, 1.0, 1.0, -1.0],
    );
    let qp = (p, vec![0.1, -0.2], a, vec![0.0, -1.0, -1.0], 1);
    let s = ipm(&qp, 1e-4);
    println!(
        "infeasible: {:?} after {} iterations",
        s.solution.status, s.solution.iterations
    );
    assert!(
        matches!(
            s.solution.status,
            SolverStatus::MaxIterations | SolverStatus::NumericalError
        ),
        "{:?} after {}",
        s.solution.status,
        s.solution.iterations
    );
}

#[test]
fn an_updated_solver_solves_as_one_built_fresh() {
    let first = random_qp(3, 60, 20, 80);
    // Same pattern, other values: scale and shift every value of the first problem.
    let (p, q, a, b, neq) = first.clone();
    let mut second = (p.clone(), q.clone(), a.clone(), b.clone(), neq);
    second.0.nzval.iter_mut().for_each(|v| *v *= 1.3);
    second.1.iter_mut().for_each(|v| *v = 0.7 * *v - 0.2);
    second.2.nzval.iter_mut().for_each(|v| *v *= 0.9);
    second.3.iter_mut().for_each(|v| *v += 0.3);
    let mut updated = ipm(&first, 1e-6);
    let j1 = updated.solution.obj_val;
    updated
        .update_data(&second.0.nzval, &second.1, &second.2.nzval, &second.3)
        .unwrap();
    updated.solve();
    let fresh = ipm(&second, 1e-6);
    assert_eq!(updated.solution.status, SolverStatus::Solved);
    assert_eq!(fresh.solution.status, SolverStatus::Solved);
    // Nothing depends on the first values: the same iterates to the bit.
    assert_eq!(updated.solution.x, fresh.solution.x);
    assert_eq!(updated.solution.z, fresh.solution.z);
    assert_eq!(updated.solution.obj_val, fresh.solution.obj_val);
    assert!((j1 - fresh.solution.obj_val).abs() > 1e-3);
    let c = clarabel(&second, 1e-6);
    let jc = c.solution.obj_val;
    assert!((jc - fresh.solution.obj_val).abs() <= 1e-5 * (1.0 + jc.abs()));
}
