//! The MPC's own QP solver against clarabel (the reference) on random QPs of this problem
//! (built by `LowLevelMpc` from random states, paths, static obstacles and tracks), and on
//! degenerate and infeasible problems.
#![allow(clippy::needless_range_loop)]

// The controller's MPC test fixtures, shared with its own tests (this test lives here, not in
// the controller crate, so that clarabel is not even a dev-dependency of the controller).
#[path = "../../controller/tests/mpc_common/mod.rs"]
mod mpc_common;
// The DenseQp-to-clarabel conversion and the reference settings, shared with the qp_peers bench.
#[path = "../../benches/benches/common/clarabel_qp.rs"]
mod clarabel_qp;
use clarabel::solver::{DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use controller::mpc::qp::{ActiveSetSolver, DenseQp, QpStatus};
use controller::mpc::{LowLevelMpc, MpcInput, MpcOutput};
use ipc_types::{Actuation, EgoEstimate, MapObstacle, MapSnapshot, Pose, TrackList};
use mpc_common::*;

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// Solves `qp` with clarabel: `min ½zᵀHz + gᵀz, Az + s = b, s ≥ 0`.
fn clarabel(qp: &DenseQp) -> (SolverStatus, Vec<f64>, f64) {
    let m = qp.m;
    let c = clarabel_qp::to_clarabel(qp);
    let settings = clarabel_qp::reference_settings();
    let cones = [NonnegativeConeT(m)];
    let mut s = DefaultSolver::new(&c.p, &c.g, &c.a, &c.b, &cones, settings).expect("clarabel");
    s.solve();
    let x = s.solution.x.clone();
    let f = qp.objective(&x);
    let status = s.solution.status;
    // Polish (as OSQP does): the equality-constrained optimum on clarabel's active set, solved
    // exactly; used as the reference when it is feasible and at least as good. An interior
    // point stops at 1e-12 gap, which in the flat directions of the MPC Hessian (small input
    // weights next to 1e4 slack weights) still leaves ~1e-5 in the solution.
    if let Some(xp) = polish(qp, &x, &s.solution.z) {
        let fp = qp.objective(&xp);
        if qp.max_violation(&xp) <= 1e-9 * (1.0 + max_abs(&qp.b[..m]))
            && fp <= f + 1e-12 * f.abs().max(1.0)
        {
            return (status, xp, fp);
        }
    }
    (status, x, f)
}

fn polish(qp: &DenseQp, x: &[f64], z: &[f64]) -> Option<Vec<f64>> {
    let n = qp.n;
    let act: Vec<usize> = (0..qp.m)
        .filter(|&i| qp.b[i] - qp.row_dot(i, x) < 1e-7 * (1.0 + qp.b[i].abs()) && z[i] > 1e-9)
        .collect();
    let q = act.len();
    let mut k = nalgebra::DMatrix::<f64>::zeros(n + q, n + q);
    let mut rhs = nalgebra::DVector::<f64>::zeros(n + q);
    for i in 0..n {
        for j in 0..n {
            k[(i, j)] = qp.h_at(i, j);
        }
        rhs[i] = -qp.g[i];
    }
    for (r, &i) in act.iter().enumerate() {
        for j in 0..n {
            k[(n + r, j)] = qp.row(i)[j];
            k[(j, n + r)] = qp.row(i)[j];
        }
        rhs[n + r] = qp.b[i];
    }
    let sol = k.lu().solve(&rhs)?;
    if sol.iter().any(|v| !v.is_finite()) || (0..q).any(|r| sol[n + r] < -1e-6) {
        return None;
    }
    Some(sol.as_slice()[..n].to_vec())
}

/// Returns (relative objective difference, relative solution difference); the latter is 0 for
/// a sample certified by its KKT conditions instead (counted by the caller).
fn compare(qp: &DenseQp, solver: &mut ActiveSetSolver, label: &str) -> (f64, f64) {
    let r = solver.solve(qp, 10_000, false);
    assert_eq!(r.status, QpStatus::Optimal, "{label}: ours {r:?}");
    let ours = solver.solution()[..qp.n].to_vec();
    assert!(
        qp.max_violation(&ours) <= 1e-7 * (1.0 + max_abs(&qp.b[..qp.m])),
        "{label}"
    );
    let (st, x, f) = clarabel(qp);
    assert!(
        matches!(st, SolverStatus::Solved | SolverStatus::AlmostSolved),
        "{label}: clarabel {st:?}"
    );
    let df = (r.objective - f).abs() / f.abs().max(1.0);
    let scale = max_abs(&x).max(1.0);
    let dx = ours
        .iter()
        .zip(&x)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
        / scale;
    assert!(
        df <= 1e-6,
        "{label}: objective ours {} clarabel {f} (rel {df:e})",
        r.objective
    );
    if dx > 1e-6 {
        // Where an interior point leaves ~1e-6 in flat directions, certify ours instead: the
        // KKT conditions (stationarity, dual feasibility, primal feasibility) hold to 1e-8 and
        // its objective is not above clarabel's — for a strictly convex QP that is the unique
        // optimum.
        let kkt = kkt_residual(qp, solver);
        let scale = max_abs(&qp.g[..qp.n]).max(1.0);
        assert!(
            kkt <= 1e-8 * scale
                && solver.active_duals().iter().all(|&u| u >= 0.0)
                && r.objective <= f + 1e-12 * f.abs().max(1.0),
            "{label}: solution differs by {dx:e} (relative), KKT residual {kkt:e}, objectives {} / {f}",
            r.objective
        );
        return (df, 0.0);
    }

    (df, dx)
}

fn kkt_residual(qp: &DenseQp, solver: &ActiveSetSolver) -> f64 {
    let x = solver.solution();
    let mut grad = vec![0.0; qp.n];
    for i in 0..qp.n {
        grad[i] = qp.g[i];
        for j in 0..qp.n {
            grad[i] += qp.h_at(i, j) * x[j];
        }
    }
    for (&row, &u) in solver.active_rows().iter().zip(solver.active_duals()) {
        for j in 0..qp.n {
            grad[j] += u * qp.row(row)[j];
        }
    }
    max_abs(&grad)
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

#[test]
fn random_mpc_qps_agree_with_clarabel() {
    // Debug builds run a sample; `--release` runs the full set (clarabel on the dense
    // 130-variable no-blocking QPs is slow unoptimised).
    let count: usize = if cfg!(debug_assertions) { 40 } else { 1500 };
    let methods = ["1", "2", "3", "4", "\"auto\""];
    let mut mpcs: Vec<LowLevelMpc> = methods
        .iter()
        .map(|m| {
            LowLevelMpc::new(&params(&format!(
                "[controller]\nkind = \"mpc\"\nmoving_obstacle_method = {m}"
            )))
            .unwrap()
        })
        .collect();
    let mut unblocked = LowLevelMpc::new(&params(
        "[controller]\nkind = \"mpc\"\n[controller.mpc]\nmove_blocking = false",
    ))
    .unwrap();
    let paths = [
        straight_path(120.0, 10.0, 0.0),
        curved_path(25.0, 40.0, 8.0),
    ];
    let mut rng = Lcg(12345);
    let mut out = MpcOutput::default();
    let mut worst = (0.0f64, 0.0f64);
    let mut with_obstacle_rows = 0;
    let mut certified = 0;
    let mut solver = ActiveSetSolver::new(mpcs[0].qp().cap_n(), mpcs[0].qp().cap_m());
    let mut solver_nb = ActiveSetSolver::new(unblocked.qp().cap_n(), unblocked.qp().cap_m());
    for i in 0..count {
        let path = &paths[i % 2];
        let pts = path.points();
        let pi = (rng.next() * (pts.len() as f64 * 0.7)) as usize;
        let pp = pts[pi];
        let est = EgoEstimate {
            pose: Pose {
                x: pp.x + rng.range(-1.5, 1.5),
                y: pp.y + rng.range(-1.5, 1.5),
                heading: pp.heading + rng.range(-0.3, 0.3),
                speed: rng.range(0.0, 15.0),
            },
            curvature: rng.range(-0.05, 0.05),
            ..Default::default()
        };
        let mut map = MapSnapshot::default();
        let ns = (rng.next() * 11.0) as usize;
        for k in 0..ns {
            let q = pts[(pi + 10 + (rng.next() * 120.0) as usize).min(pts.len() - 1)];
            map.obstacles[k] = MapObstacle {
                x: q.x + rng.range(-6.0, 6.0),
                y: q.y + rng.range(-6.0, 6.0),
                radius: rng.range(0.3, 2.5),
                id: k as u32,
                hits: 3,
            };
        }
        map.count = ns as u32;
        let mut tracks = TrackList::default();
        let nt = (rng.next() * 4.0) as usize;
        for k in 0..nt {
            let q = pts[(pi + 20 + (rng.next() * 60.0) as usize).min(pts.len() - 1)];
            let h = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
            let sp = rng.range(0.0, 5.0);
            // Start where it will cross the path point q in about 1-4 s.
            let tc = rng.range(1.0, 4.0);
            tracks.tracks[k] = cv_track(
                k as u32 + 1,
                q.x - sp * tc * h.cos(),
                q.y - sp * tc * h.sin(),
                h,
                sp,
                rng.range(0.5, 1.5),
            );
        }
        tracks.count = nt as u32;
        let input = MpcInput {
            estimate: est,
            path,
            map: &map,
            tracks: &tracks,
            tick: i as u64,
            time_s: i as f64 * 0.02,
        };
        let last = Actuation {
            vref_mps: (est.pose.speed + rng.range(-1.0, 1.0)).max(0.0),
            curvature_demand_1pm: rng.range(-0.05, 0.05),
            brake_demand_mps2: rng.range(0.0, 2.0).max(0.0),
            ..Default::default()
        };
        let (mpc, s) = if i % 20 == 19 {
            (&mut unblocked, &mut solver_nb)
        } else {
            (&mut mpcs[i % methods.len()], &mut solver)
        };
        mpc.reset();
        mpc.set_last_command(&last, rng.range(-2.0, 2.0), rng.range(0.0, 2.0));
        mpc.step(&input, &mut out);
        let qp = mpc.qp();
        if qp.n > 1 + 3 * mpc.block_count() {
            with_obstacle_rows += 1;
        }
        let (df, dx) = compare(qp, s, &format!("sample {i}"));
        if dx == 0.0 {
            certified += 1;
        }
        worst = (worst.0.max(df), worst.1.max(dx));
    }
    eprintln!(
        "{count} QPs ({with_obstacle_rows} with obstacles): worst relative objective {:e}, \
         solution {:e}; {certified} certified by KKT where clarabel's solution was less accurate",
        worst.0, worst.1
    );
    assert!(with_obstacle_rows > count / 2);
}

fn small_qp(rows: &[(&[f64], f64)], h: &[f64], g: &[f64]) -> DenseQp {
    let n = g.len();
    let mut qp = DenseQp::new(n, rows.len());
    qp.reset(n);
    for i in 0..n {
        for j in 0..n {
            qp.h_add(i, j, h[i * n + j]);
        }
        qp.g[i] = g[i];
    }
    for (a, b) in rows {
        let r = qp.push_row(0, n, *b).unwrap();
        qp.row_mut(r).copy_from_slice(a);
    }
    qp
}

#[test]
fn degenerate_qps_agree_with_clarabel() {
    let h = [2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 2.0];
    let g = [-4.0, -4.0, -4.0];
    // Duplicated rows, a redundant combination, a zero row with b ≥ 0, and more active
    // constraints than needed at a vertex (all pass through the optimum (1,1,0)).
    let cases: Vec<Vec<(&[f64], f64)>> = vec![
        vec![(&[1.0, 1.0, 0.0], 2.0), (&[1.0, 1.0, 0.0], 2.0)],
        vec![
            (&[1.0, 1.0, 0.0], 2.0),
            (&[2.0, 2.0, 0.0], 4.0),
            (&[0.0, 0.0, 0.0], 0.0),
        ],
        vec![
            (&[0.0, 0.0, 1.0], 0.0),
            (&[1.0, 1.0, 1.0], 2.0),
            (&[1.0, 1.0, 0.0], 2.0),
            (&[1.0, 0.0, 1.0], 1.0),
            (&[0.0, 1.0, 1.0], 1.0),
        ],
        // Weakly active: the constraint passes exactly through the unconstrained optimum.
        vec![(&[1.0, 0.0, 0.0], 2.0), (&[0.0, 1.0, 0.0], 5.0)],
    ];
    for (i, rows) in cases.iter().enumerate() {
        let qp = small_qp(rows, &h, &g);
        let mut s = ActiveSetSolver::new(3, rows.len());
        compare(&qp, &mut s, &format!("degenerate {i}"));
    }
}

#[test]
fn infeasible_qps_are_reported_like_clarabel() {
    let h = [2.0, 0.0, 0.0, 2.0];
    let g = [0.0, 0.0];
    let cases: Vec<Vec<(&[f64], f64)>> = vec![
        vec![(&[1.0, 0.0], -1.0), (&[-1.0, 0.0], -1.0)],
        vec![
            (&[1.0, 1.0], 1.0),
            (&[-1.0, 0.0], -1.0),
            (&[0.0, -1.0], -1.0),
        ],
        vec![(&[0.0, 0.0], -1.0)],
    ];
    for (i, rows) in cases.iter().enumerate() {
        let qp = small_qp(rows, &h, &g);
        let mut s = ActiveSetSolver::new(2, rows.len());
        let r = s.solve(&qp, 1000, false);
        assert_eq!(r.status, QpStatus::Infeasible, "case {i}");
        let (st, _, _) = clarabel(&qp);
        assert_eq!(st, SolverStatus::PrimalInfeasible, "case {i}");
    }
}

#[test]
fn warm_start_gives_the_same_answer() {
    let mut mpc = LowLevelMpc::new(&params("[controller]\nkind = \"mpc\"")).unwrap();
    let path = straight_path(120.0, 10.0, 8.0);
    let mut map = MapSnapshot::default();
    map.obstacles[0] = MapObstacle {
        x: 30.0,
        y: 1.0,
        radius: 2.0,
        id: 0,
        hits: 3,
    };
    map.count = 1;
    let tracks = TrackList::default();
    let mut out = MpcOutput::default();
    let mut cold = ActiveSetSolver::new(mpc.qp().cap_n(), mpc.qp().cap_m());
    let mut warm = ActiveSetSolver::new(mpc.qp().cap_n(), mpc.qp().cap_m());
    for k in 0..20 {
        let est = EgoEstimate {
            pose: Pose {
                x: 10.0 + 0.16 * k as f64,
                y: 0.0,
                heading: 0.0,
                speed: 8.0,
            },
            ..Default::default()
        };
        let input = MpcInput {
            estimate: est,
            path: &path,
            map: &map,
            tracks: &tracks,
            tick: k,
            time_s: k as f64 * 0.02,
        };
        mpc.step(&input, &mut out);
        let a = cold.solve(mpc.qp(), 10_000, false);
        let b = warm.solve(mpc.qp(), 10_000, true);
        assert_eq!(a.status, QpStatus::Optimal);
        assert_eq!(b.status, QpStatus::Optimal);
        assert!((a.objective - b.objective).abs() <= 1e-9 * a.objective.abs().max(1.0));
        for (x, y) in cold.solution()[..mpc.qp().n].iter().zip(warm.solution()) {
            assert!((x - y).abs() < 1e-8);
        }
    }
}
