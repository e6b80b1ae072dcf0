//! High-level planner from scratch with every static obstacle known (the `truck-sim plan` case):
//! hybrid A* warm start + SCP + dense check + resampling, default parameters of each scenario.
//! Targets (issue 4): ≤ 20 ms median, ≤ 50 ms max for the four scenarios of section 5.2;
//! ≤ 200 ms for `parking_lot`. Run: `cargo bench -p benches --bench planner`. Group `planner`
//! uses each scenario's parameters (default budget 150 ms); `planner_budget50ms` the same with
//! `time_budget_ms = 50`, to show the time / objective trade-off of the best-so-far answer.

use criterion::{criterion_group, criterion_main, Criterion};
use ipc_types::msg::PathMsg;
use planner::HighLevelPlanner;
use std::path::PathBuf;
use std::time::{Duration, Instant};

fn bench(c: &mut Criterion) {
    run(c, "planner", None);
    // The same with a 50 ms budget: the best safe iterate so far is returned when it runs out.
    run(c, "planner_budget50ms", Some(50.0));
}

fn run(c: &mut Criterion, group: &str, budget_ms: Option<f64>) {
    let mut g = c.benchmark_group(group);
    g.sample_size(20);
    g.measurement_time(Duration::from_secs(8));
    for name in [
        "free_space",
        "one_obstacle",
        "two_obstacles",
        "narrow_passage",
        "u_turn",
        "parking_lot",
    ] {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"));
        let l = config::load_scenario(&p).expect("scenario");
        let s = &l.scenario;
        let (start, goal, obs) = planner::offline_request(s);
        let mut params = l.params.clone();
        if let Some(b) = budget_ms {
            params.planner.time_budget_ms = b;
        }
        let mut planner = HighLevelPlanner::new(&params, &s.map).expect("planner");
        let mut out = Box::<PathMsg>::default();
        // Worst case over the run, printed next to criterion's statistics.
        let mut worst = Duration::ZERO;
        let mut last = None;
        g.bench_function(name, |b| {
            b.iter(|| {
                let t = Instant::now();
                let r = planner.plan(&start, &goal, &obs, &mut out);
                worst = worst.max(t.elapsed());
                last = Some(r);
            })
        });
        if let Some(r) = last {
            println!(
                "{group}/{name}: max {:.1} ms; last: status {:?} source {:?} iterations {} objective {:.2} step {:.2e} kkt {:.2e} out_of_time {}; split: search {:.1} ms, qp {:.1} ms, build {:.1} ms, intervals {}",
                worst.as_secs_f64() * 1e3,
                r.status,
                r.source,
                r.iterations,
                r.objective,
                r.step_norm,
                r.kkt_residual,
                r.out_of_time,
                r.search_time.as_secs_f64() * 1e3,
                r.qp_time.as_secs_f64() * 1e3,
                r.build_time.as_secs_f64() * 1e3,
                r.intervals
            );
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
