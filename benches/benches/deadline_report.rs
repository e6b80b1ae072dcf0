//! Deadline report of the full controller tick (issue 5): records the sensor frames and the
//! planner's answers of real closed-loop runs of the MPC scenarios (plant, controller and
//! planner in one process, lockstep, deterministic), then replays the recorded ticks through a
//! fresh controller and times every tick (estimator + plan logic + MPC + command limits) and
//! every QP solve. Prints p50 / p99 / p99.9 / max against the control period. The replay is
//! repeated (`DEADLINE_PASSES`, default 3) side by side, each tick by every pass's controller
//! before the next tick, and the per-tick best over the passes is printed as well: on a shared
//! machine that line shows the cost of the code, the first pass the cost with whatever else
//! runs. One line per scenario gives its own first-pass percentiles, so
//! the load case of the issue (busy_road: 10 static and 3 moving obstacles) can be read apart
//! from the pooled figures. The first pass is also split into stages: the estimator (EKF, map,
//! tracker) on every tick, and the MPC's preparation (reference, linearisation, obstacle
//! selection, track update), method selection (on the ticks that had one), QP build and QP
//! solve on the ticks the MPC solved; the rest of a tick is the plan logic and the command
//! limits.
//!
//! Before the replay the report spins for a second reading the clock and counts the gaps in
//! which this thread did not run (the machine's stalls: interrupts, the kernel's scheduler
//! tick, the host taking the vCPU); after it, it counts the first-pass ticks that took more than
//! [`STALL_EXCESS_NS`] over their per-tick best and sets that beside what the stall rate
//! predicts for a tick of the first pass's mean length. `DEADLINE_DUMP=FILE` writes every
//! replayed tick's first-pass stages (ns) as one line each, with a header.
//!
//! `DEADLINE_METHOD=1|2|3|4|auto` replays every scenario under that moving-obstacle method
//! instead of its own (`[controller] moving_obstacle_method`), for the worst case of a method.
//!
//! `cargo bench -p benches --bench deadline_report`
mod common;
use common::record;
use controller::tick::{ControllerCore, TickOutput};
use std::io::Write;
use std::time::Instant;

const SCENARIOS: [&str; 9] = [
    "crossing_left",
    "crossing_right",
    "oncoming",
    "cut_in",
    "method1",
    "method2",
    "method3",
    "method4",
    // The load case: 10 static and 3 moving obstacles.
    "busy_road",
];

/// A first-pass tick this much over its per-tick best counts as hit by a stall.
const STALL_EXCESS_NS: u64 = 30_000;
/// A clock gap of the probe longer than this is a stall (the loop itself reads the clock every
/// few tens of nanoseconds).
const STALL_GAP_NS: u64 = 10_000;

/// What the probe saw: stalls per second, their p50 and max [µs], the share of the time lost.
struct Stalls {
    per_s: f64,
    p50_us: f64,
    max_us: f64,
    lost: f64,
}

/// Spins for `secs` reading the clock and returns the gaps of more than [`STALL_GAP_NS`].
fn stall_probe(secs: f64) -> Stalls {
    let mut gaps: Vec<u64> = Vec::with_capacity(4096);
    let t0 = Instant::now();
    let mut prev = 0u64;
    loop {
        let t = t0.elapsed().as_nanos() as u64;
        if t - prev > STALL_GAP_NS {
            gaps.push(t - prev);
        }
        prev = t;
        if t as f64 >= secs * 1e9 {
            break;
        }
    }
    let lost = gaps.iter().sum::<u64>() as f64 / (secs * 1e9);
    let per_s = gaps.len() as f64 / secs;
    if gaps.is_empty() {
        return Stalls {
            per_s,
            p50_us: 0.0,
            max_us: 0.0,
            lost,
        };
    }
    Stalls {
        per_s,
        p50_us: pct(&mut gaps, 0.5),
        max_us: pct(&mut gaps, 1.0),
        lost,
    }
}

fn pct(v: &mut [u64], q: f64) -> f64 {
    v.sort_unstable();
    v[((v.len() - 1) as f64 * q).round() as usize] as f64 / 1000.0
}

/// Percentiles line of `v` (ns) in µs.
fn line(v: &mut [u64]) -> String {
    format!(
        "p50 {:.0} µs, p99 {:.0} µs, p99.9 {:.0} µs, max {:.0} µs",
        pct(v, 0.5),
        pct(v, 0.99),
        pct(v, 0.999),
        pct(v, 1.0)
    )
}

fn main() {
    // The replay is deterministic, so every tick can be replayed several times: the first pass
    // is the report proper (what a tick costs on this machine, preemption included); the
    // per-tick best over all passes is the cost of the code with the other load on a shared
    // machine mostly filtered out (it is the line to compare two versions by).
    let passes: usize = std::env::var("DEADLINE_PASSES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3)
        .max(1);
    let mut ticks: Vec<u64> = Vec::new();
    let mut solves: Vec<u64> = Vec::new();
    let mut best_ticks: Vec<u64> = Vec::new();
    let mut best_solves: Vec<u64> = Vec::new();
    // First pass, per stage: estimator (every tick), then the MPC's stages on the ticks it
    // solved (method selection only on the ticks that had one).
    let mut est_ns: Vec<u64> = Vec::new();
    let mut prepare_ns: Vec<u64> = Vec::new();
    let mut select_ns: Vec<u64> = Vec::new();
    let mut build_ns: Vec<u64> = Vec::new();
    let mut supervisor_ns: Vec<u64> = Vec::new();
    let mut interventions = 0u64;
    // (best tick ns, scenario, tick, first pass: prepare, select, build, solve ns, QP iterations)
    let mut slowest: Vec<(u64, &str, u64, [u64; 4], u32)> = Vec::new();
    let method = std::env::var("DEADLINE_METHOD").ok().map(|v| {
        v.parse::<config::MovingObstacleMethod>()
            .unwrap_or_else(|e| panic!("DEADLINE_METHOD={v}: {e}"))
    });
    if let Some(m) = method {
        println!("every scenario under moving-obstacle method {}", m.as_str());
    }
    let stalls = stall_probe(1.0);
    println!(
        "machine stalls (1 s spinning on the clock, gaps over {} µs): {:.0}/s, p50 {:.0} µs, \
         max {:.0} µs, {:.1} % of the time",
        STALL_GAP_NS / 1000,
        stalls.per_s,
        stalls.p50_us,
        stalls.max_us,
        100.0 * stalls.lost
    );
    let mut dump = std::env::var("DEADLINE_DUMP").ok().map(|p| {
        let mut f = std::io::BufWriter::new(
            std::fs::File::create(&p).unwrap_or_else(|e| panic!("DEADLINE_DUMP={p}: {e}")),
        );
        writeln!(
            f,
            "scenario tick first_ns best_ns estimator_ns supervisor_ns prepare_ns select_ns \
             build_ns solve_ns qp_iterations qp_vars qp_rows"
        )
        .expect("DEADLINE_DUMP");
        f
    });
    let mut hit = 0usize;
    let mut period_us = 0.0;
    let mut misses = 0usize;
    for name in SCENARIOS {
        let rec = record(name, method);
        let period = rec.loaded.params.controller.period_ns();
        period_us = period as f64 / 1000.0;
        let (t0_len, s0_len) = (ticks.len(), solves.len());
        // The passes run side by side: every recorded tick is replayed by each of `passes`
        // controllers in turn before the next tick, so the per-tick best compares replays a
        // few hundred microseconds apart. A slow stretch of this shared machine (another job,
        // a throttled vCPU) lasts milliseconds to seconds and now hits all replays of a tick
        // or none, where sequential passes, tens of seconds apart, each met it on other ticks.
        // Controller 0 is the first pass; between two of its ticks the others have run, so its
        // caches are as cold as a real controller's between periods (the plant and the
        // recorder run there).
        let mut cores: Vec<ControllerCore> = (0..passes)
            .map(|_| ControllerCore::new(&rec.loaded, true).expect("controller"))
            .collect();
        let mut outs: Vec<Box<TickOutput>> = (0..passes).map(|_| Box::default()).collect();
        let mut next = 0;
        for f in &rec.frames {
            let mut best_tick = u64::MAX;
            let mut best_solve = u64::MAX;
            let mut solved = false;
            let mut split = [0u64; 4];
            let mut iterations = 0u32;
            for (pass, (core, out)) in cores.iter_mut().zip(outs.iter_mut()).enumerate() {
                let t0 = Instant::now();
                core.step(f, out);
                let dt = t0.elapsed().as_nanos() as u64;
                best_tick = best_tick.min(dt);
                if pass == 0 {
                    ticks.push(dt);
                    est_ns.push(core.estimator_ns());
                    supervisor_ns.push(core.supervisor_ns());
                    if dt > period {
                        misses += 1;
                    }
                }
                if let Some(m) = core.mpc_output().filter(|m| m.solves > 0) {
                    solved = true;
                    best_solve = best_solve.min(m.solve_ns);
                    if pass == 0 {
                        split = [m.prepare_ns, m.select_ns, m.build_ns, m.solve_ns];
                        iterations = m.iterations;
                        solves.push(m.solve_ns);
                        prepare_ns.push(m.prepare_ns);
                        build_ns.push(m.build_ns);
                        if m.select_ns > 0 {
                            select_ns.push(m.select_ns);
                        }
                    }
                }
            }
            best_ticks.push(best_tick);
            let first = ticks[ticks.len() - 1];
            if first > best_tick + STALL_EXCESS_NS {
                hit += 1;
            }
            if let Some(d) = dump.as_mut() {
                let (v, r) = cores[0]
                    .mpc_output()
                    .map_or((0, 0), |m| (m.qp_vars, m.qp_rows));
                let [p, se, b, so] = split;
                writeln!(
                    d,
                    "{name} {} {first} {best_tick} {} {} {p} {se} {b} {so} {iterations} {v} {r}",
                    f.tick,
                    est_ns[est_ns.len() - 1],
                    supervisor_ns[supervisor_ns.len() - 1],
                )
                .expect("DEADLINE_DUMP");
            }
            slowest.push((best_tick, name, f.tick, split, iterations));
            if solved {
                best_solves.push(best_solve);
            }
            while next < rec.answers.len() && rec.answers[next].0 == f.tick {
                for core in &mut cores {
                    core.on_path(&rec.answers[next].1);
                }
                next += 1;
            }
        }
        interventions += u64::from(cores[0].supervisor().state().interventions);
        println!(
            "{name}: {} ticks replayed ({passes} passes), {} plan answers; first pass: tick {}; \
             QP {}",
            ticks.len() - t0_len,
            rec.answers.len(),
            line(&mut ticks[t0_len..].to_vec()),
            line(&mut solves[s0_len..].to_vec())
        );
    }
    let n = ticks.len();
    let mean_us = ticks.iter().sum::<u64>() as f64 / n as f64 / 1000.0;
    println!(
        "deadline report over {n} ticks of {} scenarios (period {period_us:.0} µs):",
        SCENARIOS.len()
    );
    println!(
        "  full controller tick: {}; ticks over the period: {misses}",
        line(&mut ticks)
    );
    let solved = solves.len();
    println!(
        "  QP solve:             {} ({solved} solved ticks)",
        line(&mut solves)
    );
    println!("  stages of the first pass:");
    println!("  estimator:            {}", line(&mut est_ns));
    println!("  MPC preparation:      {}", line(&mut prepare_ns));
    if select_ns.is_empty() {
        println!("  method selection:     no tick had one");
    } else {
        let n = select_ns.len();
        println!(
            "  method selection:     {} ({n} ticks)",
            line(&mut select_ns)
        );
    }
    println!("  QP build:             {}", line(&mut build_ns));
    println!("  QP solve:             {}", line(&mut solves));
    println!(
        "  safety supervisor:    {} ({interventions} interventions)",
        line(&mut supervisor_ns)
    );
    if passes > 1 {
        // A stall that falls inside a tick adds its length to that tick only: the share of
        // first-pass ticks that are hit is about the stall rate times the mean tick.
        println!(
            "  first-pass ticks more than {} µs over their best of {passes}: {:.2} % \
             (the probe's {:.0} stalls/s x the mean first-pass tick {mean_us:.0} µs: {:.2} %)",
            STALL_EXCESS_NS / 1000,
            100.0 * hit as f64 / n as f64,
            stalls.per_s,
            100.0 * stalls.per_s * mean_us * 1e-6
        );
        println!("  per-tick best of {passes} side-by-side passes:");
        println!("  full controller tick: {}", line(&mut best_ticks));
        println!("  QP solve:             {}", line(&mut best_solves));
        // Where the slowest ticks went: their first pass split into the MPC's stages.
        slowest.sort_unstable_by_key(|s| std::cmp::Reverse(s.0));
        println!(
            "  slowest ticks (best of {passes}; first pass: preparation / method selection / \
             QP build / QP solve µs, QP iterations):"
        );
        for (t, name, tick, sp, it) in slowest.iter().take(5) {
            let us = |ns: u64| ns as f64 / 1000.0;
            println!(
                "    {name} tick {tick}: {:.0} µs ({:.0} / {:.0} / {:.0} / {:.0}, {it} iterations)",
                us(*t),
                us(sp[0]),
                us(sp[1]),
                us(sp[2]),
                us(sp[3])
            );
        }
    }
}
