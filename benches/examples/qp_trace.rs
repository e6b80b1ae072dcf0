//! Where the MPC's QP solves spend their work, on one recorded shipped scenario.
//!
//! ```sh
//! cargo run --release -p benches --example qp_trace -- [SCENARIO] [MIN_STEPS] [CANDIDATES] [HOT_TICK]
//! # default: busy_road 30 15 (ActiveSetSolver::candidates); HOT_TICK: solve that tick's QP
//! # 20 000 times (for perf record)
//! ```
//!
//! Records SCENARIO in closed loop as the deadline report does (`common::record`) and replays
//! its ticks through a `ControllerCore` with a shadow `LowLevelMpc` beside it (as the
//! `qp_peers` bench does), so the shadow's QP is the one the controller solved. For every tick
//! whose final QP took at least MIN_STEPS active-set changes it prints the shadow's solver
//! statistics (`SolveStats`: rows from the hint, rows from scans, drops, full scans, row
//! evaluations) and those of a cold solve of the same QP.
//!
//! The shadow's solver uses CANDIDATES too (its inputs are the core's, whose own solver keeps
//! the default), and the summary counts its ticks whose final QP was not optimal (the iteration
//! budget, `[mpc] max_iterations`, ran out: a fallback) and its most steps in one tick.
//!
//! Beside that, a chain of solvers with `candidates = CANDIDATES` solves every final QP warm
//! (from its own previous solve, so without the method selections' save and restore of the
//! hint), timed as the best of 3; the summary gives its p50 / p99 / p99.9 / max, its row
//! evaluations, and the largest difference of its solutions and objectives from a cold solve
//! with the default settings. Compare CANDIDATES 0 (every step scans all rows) and 15 in the
//! same minutes.
#[path = "../benches/common/mod.rs"]
mod common;
#[path = "../benches/common/shadow.rs"]
mod shadow;
use controller::mpc::qp::{ActiveSetSolver, QpStatus, MAX_CANDIDATES};
use shadow::ShadowReplay;
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let name = args.next().unwrap_or_else(|| "busy_road".into());
    let arg = |s: Option<String>, d: usize| s.map_or(d, |s| s.parse().expect("a number"));
    let min_steps = arg(args.next(), 30) as u32;
    let candidates = arg(args.next(), MAX_CANDIDATES);
    // HOT_TICK: solve that tick's QP again and again (warm, from the chain's state before it),
    // for a profiler.
    let hot_tick = args.next().map(|s| s.parse::<u64>().expect("a tick"));

    let rec = common::record(&name, None);
    let mut replay = ShadowReplay::new(&rec);
    replay.shadow.set_qp_candidates(candidates);
    // (ticks with a solve, ticks whose final QP was not optimal, most steps in one tick, ticks
    // over 100 steps) of the shadow
    let (mut solved, mut not_optimal, mut most, mut over) = (0u32, 0u32, 0u32, 0u32);
    let mut chain: Option<ActiveSetSolver> = None;
    // (best ns, tick, steps, row evaluations) of the chain's solves
    let mut times = Vec::new();
    let (mut evals, mut max_dx, mut max_dobj) = (0u64, 0.0f64, 0.0f64);
    while let Some(t) = replay.next_tick() {
        if t.core.is_none() || t.shadow.solves == 0 {
            continue;
        }
        let (sout, shadow, tick) = (t.shadow, t.shadow_mpc, t.tick);
        solved += 1;
        not_optimal += u32::from(sout.qp_status != QpStatus::Optimal);
        most = most.max(sout.iterations);
        over += u32::from(sout.iterations > 100);
        let qp = shadow.qp();
        let s = shadow.solver_stats();
        let mut cold = ActiveSetSolver::new(qp.cap_n(), qp.cap_m());
        let rc = cold.solve(qp, 10_000, false);
        let cs = cold.stats();
        if s.hinted_adds + s.scanned_adds + s.drops >= min_steps {
            println!(
                "tick {} ({} solves this tick, {} steps): n {} m {} | final solve: hint {} scan {} \
                 drop {}, {} scans, {} row evaluations | cold: {} steps, {} scans, {} row \
                 evaluations, {} active",
                tick,
                sout.solves,
                sout.iterations,
                qp.n,
                qp.m,
                s.hinted_adds,
                s.scanned_adds,
                s.drops,
                s.scans,
                s.row_evals,
                rc.iterations,
                cs.scans,
                cs.row_evals,
                rc.active
            );
        }
        let ch = chain.get_or_insert_with(|| {
            let mut s = ActiveSetSolver::new(qp.cap_n(), qp.cap_m());
            s.candidates = candidates;
            s
        });
        if hot_tick == Some(tick) {
            let t = Instant::now();
            for _ in 0..20_000 {
                let mut c = ch.clone();
                std::hint::black_box(c.solve(qp, 10_000, true));
            }
            println!(
                "tick {}: 20 000 solves, {:.1} µs each",
                tick,
                t.elapsed().as_secs_f64() / 20_000.0 * 1e6
            );
        }
        let mut best = u64::MAX;
        for _ in 0..3 {
            let mut c = ch.clone();
            let t = Instant::now();
            std::hint::black_box(c.solve(qp, 10_000, true));
            best = best.min(t.elapsed().as_nanos() as u64);
        }
        let r = ch.solve(qp, 10_000, true);
        let st = ch.stats();
        times.push((best, tick, r.iterations, st.row_evals));
        evals += st.row_evals as u64;
        let dx = ch.solution()[..qp.n]
            .iter()
            .zip(&cold.solution()[..qp.n])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        max_dx = max_dx.max(dx);
        max_dobj = max_dobj.max((r.objective - rc.objective).abs() / (1.0 + rc.objective.abs()));
    }
    if times.is_empty() {
        println!("{name}: no QP solved");
        return;
    }
    times.sort_unstable();
    let q = |p: f64| times[((times.len() - 1) as f64 * p).round() as usize].0 as f64 / 1e3;
    println!(
        "{name}, candidates {candidates}: {} warm solves, p50 {:.1} p99 {:.1} p99.9 {:.1} max \
         {:.1} µs, {evals} row evaluations; max |Δz| to a cold solve {max_dx:.1e}, max rel. \
         objective difference {max_dobj:.1e}",
        times.len(),
        q(0.5),
        q(0.99),
        q(0.999),
        q(1.0)
    );
    println!(
        "  shadow MPC (candidates {candidates}): {solved} ticks with a QP, {not_optimal} with a \
         final QP not optimal, at most {most} steps in a tick, {over} ticks over 100 steps"
    );
    for (ns, tick, steps, ev) in times.iter().rev().take(3) {
        println!(
            "  slow: tick {tick}: {:.1} µs, {steps} steps, {ev} row evaluations",
            *ns as f64 / 1e3
        );
    }
}
