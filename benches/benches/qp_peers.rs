//! Peers side by side (issue 21): the MPC's own dense dual active-set solver and clarabel on
//! the same recorded MPC QPs, in one run.
//!
//! The QPs are the ones the MPC built while driving shipped scenarios: each scenario is
//! recorded in closed loop as the deadline report does (`common::record`), then its ticks are
//! replayed through a `ControllerCore`. The core keeps its MPC to itself, so a shadow
//! `LowLevelMpc` is stepped beside it with exactly the core's inputs (the estimate, map and
//! tracks the tick wrote into its `ControllerState`, the followed path, the take-over seed and
//! the supervisor's overrides); every tick its output is checked bit for bit against the
//! core's, so its `qp()` is the QP the controller solved. One QP is kept every `STRIDE`-th
//! tick on which the MPC solved (with the QP of the tick before it, for the warm start),
//! copied out of the MPC's buffers with the same column stride.
//!
//! Then the criterion group `qp_peers` solves every kept QP with
//! - `own_active_set`: the project's solver, cold (no hint), as the MPC would without its
//!   warm start;
//! - `own_active_set_warm`: the same, warm started from the active set of the tick before
//!   (solved untimed just before), as the MPC's final solve is on ticks without a method
//!   selection;
//! - `clarabel`: clarabel 0.11 with the settings of `tests/tests/mpc_qp_vs_clarabel.rs`
//!   (verbose off, gap and feasibility tolerances 1e-12, 400 iterations; the per-QP table also
//!   times clarabel at its own default tolerances, 1e-8), timed from
//!   `DefaultSolver::new` to the end of `solve`: clarabel cannot be warm started nor updated in
//!   place when the sparsity changes, which it does from tick to tick. The conversion of the
//!   dense QP to CSC is done once beforehand and not timed.
//!
//! Before criterion, every QP is timed on its own (best of `REPEATS` runs per QP, so a
//! preempted run on this shared machine does not count) and the p50 / p99 / max per QP, the
//! ratio clarabel / own, the sizes and the objective agreement are printed.
//!
//! `cargo bench -p benches --bench qp_peers`
#[path = "common/clarabel_qp.rs"]
mod clarabel_qp;
mod common;
#[path = "common/shadow.rs"]
mod shadow;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverStatus,
};
use clarabel_qp::{to_clarabel, ClarabelQp};
use common::record;
use controller::mpc::qp::{ActiveSetSolver, DenseQp, QpStatus};
use controller::mpc::MpcOutput;
use criterion::{criterion_group, criterion_main, Criterion, SamplingMode};
use ipc_types::Actuation;
use shadow::ShadowReplay;
use std::hint::black_box;
use std::time::{Duration, Instant};

/// The deadline report's scenarios (busy_road: 10 static and 3 moving obstacles).
const SCENARIOS: [&str; 9] = [
    "crossing_left",
    "crossing_right",
    "oncoming",
    "cut_in",
    "method1",
    "method2",
    "method3",
    "method4",
    "busy_road",
];

/// One QP kept every `STRIDE` solved ticks (clarabel takes milliseconds per QP: all 12 000
/// would make one criterion iteration last minutes).
const STRIDE: usize = 40;

/// Per-QP timing outside criterion: best of this many runs.
const REPEATS: usize = 5;

/// Iteration bound of the own solver here: enough to reach the optimum cold (the MPC's own
/// per-tick budget is for warm-started solves).
const OWN_MAX_ITERATIONS: u32 = 10_000;

/// Relative objective agreement counted as "the same optimum" (as in the clarabel test).
const OBJECTIVE_REL_TOL: f64 = 1e-6;

/// A recorded QP, with the QP of the tick before it (the warm start's source).
struct Recorded {
    scenario: &'static str,
    tick: u64,
    prev: DenseQp,
    qp: DenseQp,
}

/// `src`'s problem in buffers just large enough for its rows, with the same variable
/// capacity (so the same row stride as in the MPC's own buffers) and the same row keys.
fn compact(src: &DenseQp) -> DenseQp {
    let (n, m) = (src.n, src.m);
    let mut qp = DenseQp::new(src.cap_n(), m.max(1));
    qp.reset(n);
    for i in 0..n {
        for j in 0..n {
            qp.h_add(i, j, src.h_at(i, j));
        }
    }
    qp.g[..n].copy_from_slice(&src.g[..n]);
    for i in 0..m {
        let r = qp
            .push_row(src.lo[i], src.hi[i], src.b[i])
            .expect("row capacity");
        qp.row_mut(r).copy_from_slice(src.row(i));
        qp.set_key(r, src.key[i]);
    }
    qp
}

/// clarabel's own defaults (tolerances 1e-8), verbose off: the peer as a user would run it.
fn clarabel_default_settings() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .expect("clarabel settings")
}

/// Set-up and solve with clarabel; returns the solver (status and solution).
fn clarabel_solve(c: &ClarabelQp, settings: &DefaultSettings<f64>) -> DefaultSolver<f64> {
    let cones = [NonnegativeConeT(c.b.len())];
    let mut s = DefaultSolver::new(&c.p, &c.g, &c.a, &c.b, &cones, settings.clone())
        .expect("clarabel set-up");
    s.solve();
    s
}

fn same_output(a: &MpcOutput, b: &MpcOutput) -> bool {
    let cmd = |x: &Actuation| {
        [
            x.vref_mps.to_bits(),
            x.curvature_demand_1pm.to_bits(),
            x.brake_demand_mps2.to_bits(),
        ]
    };
    cmd(&a.actuation) == cmd(&b.actuation)
        && a.actuation.mode == b.actuation.mode
        && a.status == b.status
        && a.qp_status == b.qp_status
        && a.solves == b.solves
        && a.iterations == b.iterations
        && a.objective.to_bits() == b.objective.to_bits()
        && a.qp_vars == b.qp_vars
        && a.qp_rows == b.qp_rows
}

/// Replays `name`'s recorded ticks through a controller with a shadow MPC beside it and keeps
/// one QP (and the one before it) every `STRIDE` solved ticks. Returns the number of solved
/// ticks.
fn record_qps(name: &'static str, out_qps: &mut Vec<Recorded>) -> usize {
    let rec = record(name, None);
    let mut replay = ShadowReplay::new(&rec);
    let mut solved = 0usize;
    let mut prev: Option<DenseQp> = None;
    while let Some(t) = replay.next_tick() {
        let Some(m) = t.core else {
            prev = None;
            continue;
        };
        assert!(
            same_output(m, t.shadow),
            "{name} tick {}: the shadow MPC differs from the controller's",
            t.tick
        );
        if m.solves == 0 {
            prev = None;
            continue;
        }
        let qp = t.shadow_mpc.qp();
        if solved.is_multiple_of(STRIDE) {
            if let Some(p) = prev.take() {
                out_qps.push(Recorded {
                    scenario: name,
                    tick: t.tick,
                    prev: p,
                    qp: compact(qp),
                });
            }
        }
        solved += 1;
        // Only the QP before a kept one is needed.
        prev = solved.is_multiple_of(STRIDE).then(|| compact(qp));
    }
    solved
}

fn pct_us(v: &[u64], q: f64) -> f64 {
    let mut v = v.to_vec();
    v.sort_unstable();
    v[((v.len() - 1) as f64 * q).round() as usize] as f64 / 1000.0
}

fn line(v: &[u64]) -> String {
    format!(
        "p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        pct_us(v, 0.5),
        pct_us(v, 0.99),
        pct_us(v, 1.0)
    )
}

fn spread(v: &mut [usize]) -> String {
    v.sort_unstable();
    format!("{} / {} / {}", v[0], v[v.len() / 2], v[v.len() - 1])
}

struct Peers {
    qps: Vec<Recorded>,
    cl: Vec<ClarabelQp>,
    settings: DefaultSettings<f64>,
    default_settings: DefaultSettings<f64>,
}

fn prepare() -> Peers {
    let t0 = Instant::now();
    let mut qps = Vec::new();
    let mut solved = 0;
    for name in SCENARIOS {
        solved += record_qps(name, &mut qps);
    }
    println!(
        "qp_peers: {} QPs kept (one every {STRIDE} of {solved} solved ticks of {} scenarios; \
         the shadow MPC matched the controller's output on every tick), recorded in {:.1} s",
        qps.len(),
        SCENARIOS.len(),
        t0.elapsed().as_secs_f64()
    );
    let cl = qps.iter().map(|r| to_clarabel(&r.qp)).collect();
    Peers {
        qps,
        cl,
        settings: clarabel_qp::reference_settings(),
        default_settings: clarabel_default_settings(),
    }
}

/// Times every QP on its own (best of `REPEATS`) with both solvers and prints the figures.
fn report(p: &Peers) {
    let cap_n = p.qps[0].qp.cap_n();
    let cap_m = p
        .qps
        .iter()
        .map(|r| r.qp.m.max(r.prev.m))
        .max()
        .unwrap_or(1);
    let mut own = ActiveSetSolver::new(cap_n, cap_m);
    let (mut t_cold, mut t_warm, mut t_cl, mut t_cld) = (vec![], vec![], vec![], vec![]);
    let (mut agree, mut worst_df) = (0usize, 0.0f64);
    let (mut own_optimal, mut cl_solved) = (0usize, 0usize);
    let mut iters = vec![];
    for (r, c) in p.qps.iter().zip(&p.cl) {
        let (mut best_cold, mut best_warm, mut best_cl, mut best_cld) =
            (u64::MAX, u64::MAX, u64::MAX, u64::MAX);
        for _ in 0..REPEATS {
            let t0 = Instant::now();
            black_box(own.solve(black_box(&r.qp), OWN_MAX_ITERATIONS, false));
            best_cold = best_cold.min(t0.elapsed().as_nanos() as u64);
            own.solve(&r.prev, OWN_MAX_ITERATIONS, false);
            let t0 = Instant::now();
            black_box(own.solve(black_box(&r.qp), OWN_MAX_ITERATIONS, true));
            best_warm = best_warm.min(t0.elapsed().as_nanos() as u64);
            let t0 = Instant::now();
            black_box(clarabel_solve(black_box(c), &p.settings));
            best_cl = best_cl.min(t0.elapsed().as_nanos() as u64);
            let t0 = Instant::now();
            black_box(clarabel_solve(black_box(c), &p.default_settings));
            best_cld = best_cld.min(t0.elapsed().as_nanos() as u64);
        }
        t_cold.push(best_cold);
        t_warm.push(best_warm);
        t_cl.push(best_cl);
        t_cld.push(best_cld);
        // Agreement: the own cold answer against clarabel's, objectives evaluated on the QP.
        let res = own.solve(&r.qp, OWN_MAX_ITERATIONS, false);
        iters.push(res.iterations as usize);
        let feasible =
            r.qp.max_violation(own.solution()) <= 1e-7 * (1.0 + max_abs(&r.qp.b[..r.qp.m]));
        own_optimal += usize::from(res.status == QpStatus::Optimal && feasible);
        let s = clarabel_solve(c, &p.settings);
        let ok = matches!(
            s.solution.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        );
        cl_solved += usize::from(ok);
        let f_cl = r.qp.objective(&s.solution.x);
        let df = (res.objective - f_cl).abs() / f_cl.abs().max(1.0);
        if ok && res.status == QpStatus::Optimal {
            worst_df = worst_df.max(df);
            agree += usize::from(df <= OBJECTIVE_REL_TOL);
        }
        if df > OBJECTIVE_REL_TOL {
            println!(
                "  {} tick {}: objectives own {} clarabel {f_cl} (rel {df:.1e}, clarabel {:?})",
                r.scenario, r.tick, res.objective, s.solution.status
            );
        }
    }
    let n = p.qps.len();
    let mut vars: Vec<usize> = p.qps.iter().map(|r| r.qp.n).collect();
    let mut rows: Vec<usize> = p.qps.iter().map(|r| r.qp.m).collect();
    let mut nnz: Vec<usize> = p.cl.iter().map(|c| c.a.nzval.len()).collect();
    println!(
        "  {n} QPs: variables min / median / max {}, rows {}, non-zeros of A {}",
        spread(&mut vars),
        spread(&mut rows),
        spread(&mut nnz)
    );
    println!(
        "  own optimal (and feasible to 1e-7): {own_optimal} / {n}; clarabel solved: \
         {cl_solved} / {n}; objectives within {OBJECTIVE_REL_TOL:e} relative: {agree} / {n} \
         (worst {worst_df:.1e}); own cold active-set changes min / median / max {}",
        spread(&mut iters)
    );
    println!("  per QP, best of {REPEATS} runs:");
    println!("  own active set, cold: {}", line(&t_cold));
    println!("  own active set, warm: {}", line(&t_warm));
    println!("  clarabel (1e-12):     {}", line(&t_cl));
    println!("  clarabel (defaults):  {}", line(&t_cld));
    let ratio = |q: f64| pct_us(&t_cl, q) / pct_us(&t_cold, q);
    let ratio_w = |q: f64| pct_us(&t_cl, q) / pct_us(&t_warm, q);
    let mut per_qp: Vec<u64> = t_cl
        .iter()
        .zip(&t_cold)
        .map(|(c, o)| 1000 * c / (*o).max(1))
        .collect();
    per_qp.sort_unstable();
    let total = |v: &[u64]| v.iter().sum::<u64>() as f64;
    println!(
        "  ratio clarabel / own cold: p50 {:.1}, p99 {:.1}, max {:.1}; median of the per-QP \
         ratios {:.1}; of the totals {:.1} (what criterion's figures below compare); \
         clarabel / own warm: p50 {:.1}, p99 {:.1}, totals {:.1}",
        ratio(0.5),
        ratio(0.99),
        ratio(1.0),
        per_qp[per_qp.len() / 2] as f64 / 1000.0,
        total(&t_cl) / total(&t_cold),
        ratio_w(0.5),
        ratio_w(0.99),
        total(&t_cl) / total(&t_warm)
    );
    let ratio_d = |q: f64| pct_us(&t_cld, q) / pct_us(&t_cold, q);
    println!(
        "  ratio clarabel at its default tolerances / own cold: p50 {:.1}, p99 {:.1}, max {:.1}",
        ratio_d(0.5),
        ratio_d(0.99),
        ratio_d(1.0)
    );
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

fn bench(c: &mut Criterion) {
    let p = prepare();
    report(&p);
    let cap_n = p.qps[0].qp.cap_n();
    let cap_m = p
        .qps
        .iter()
        .map(|r| r.qp.m.max(r.prev.m))
        .max()
        .unwrap_or(1);
    let mut own = ActiveSetSolver::new(cap_n, cap_m);
    let mut g = c.benchmark_group("qp_peers");
    // One iteration solves every kept QP: flat sampling, few samples.
    g.sampling_mode(SamplingMode::Flat)
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(5));
    g.bench_function("own_active_set", |b| {
        b.iter(|| {
            for r in &p.qps {
                black_box(own.solve(black_box(&r.qp), OWN_MAX_ITERATIONS, false));
            }
        })
    });
    g.bench_function("own_active_set_warm", |b| {
        b.iter_custom(|iters| {
            let mut t = Duration::ZERO;
            for _ in 0..iters {
                for r in &p.qps {
                    own.solve(&r.prev, OWN_MAX_ITERATIONS, false);
                    let t0 = Instant::now();
                    black_box(own.solve(black_box(&r.qp), OWN_MAX_ITERATIONS, true));
                    t += t0.elapsed();
                }
            }
            t
        })
    });
    // About a second per iteration: ten of them.
    g.measurement_time(Duration::from_secs(12));
    g.bench_function("clarabel", |b| {
        b.iter(|| {
            for c in &p.cl {
                black_box(clarabel_solve(black_box(c), &p.settings));
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
