//! The SCP's QP backends (`scp::QpBackend`: Clarabel, the reduced-KKT interior-point solver of
//! `planner::ipm`) on the planner's real subproblems: the six scenarios planned with each.
//! `qp_backend_timing` (ignored; `cargo test --release -p planner --test qp_backend --
//! --ignored --nocapture`) times 30 plans per scenario and backend (`QP_TIMING=ipm` or
//! `=clarabel`: one backend only).

use ipc_types::msg::{MapObstacle, PathMsg, PathStatus, Pose};
use planner::scp::QpBackend;
use planner::*;
use std::path::PathBuf;

const SCENARIOS: [&str; 6] = [
    "free_space",
    "one_obstacle",
    "two_obstacles",
    "narrow_passage",
    "u_turn",
    "parking_lot",
];

struct Case {
    params: config::Params,
    map: config::MapBounds,
    start: Pose,
    goal: Pose,
    obs: Vec<MapObstacle>,
}

fn case(name: &str) -> Case {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"));
    let l = config::load_scenario(&p).unwrap_or_else(|e| panic!("{name}: {e:?}"));
    let (start, goal, obs) = offline_request(&l.scenario);
    Case {
        params: l.params.clone(),
        map: l.scenario.map.clone(),
        start,
        goal,
        obs,
    }
}

fn plan(c: &Case, backend: QpBackend, planner: &mut Option<HighLevelPlanner>) -> PlanReport {
    let pl = planner.get_or_insert_with(|| {
        let mut p = HighLevelPlanner::new(&c.params, &c.map).expect("planner");
        p.set_qp_backend(backend);
        p
    });
    let mut out = Box::<PathMsg>::default();
    pl.plan(&c.start, &c.goal, &c.obs, &mut out)
}

#[cfg(not(debug_assertions))]
#[test]
fn both_backends_plan_the_six_scenarios_alike() {
    for name in SCENARIOS {
        let c = case(name);
        let rc = plan(&c, QpBackend::Clarabel, &mut None);
        let ri = plan(&c, QpBackend::Ipm, &mut None);
        println!(
            "{name}: clarabel J {:.4} scp {} qp iterations {} ({:?}, {:?}); ipm J {:.4} scp {} qp iterations {} ({:?}, {:?})",
            rc.objective,
            rc.iterations,
            rc.qp_iterations,
            rc.status,
            rc.source,
            ri.objective,
            ri.iterations,
            ri.qp_iterations,
            ri.status,
            ri.source
        );
        for r in [&rc, &ri] {
            assert_eq!(r.status, PathStatus::NewPath, "{name}: {r:?}");
            assert_eq!(r.source, PathSource::Optimised, "{name}: {r:?}");
            assert!(r.iterations > 0 && r.qp_iterations > 0, "{name}: {r:?}");
        }
        let rel = (rc.objective - ri.objective).abs() / rc.objective.abs();
        assert!(
            rel <= 5e-3,
            "{name}: ipm J {} vs clarabel {} ({:.2} %)",
            ri.objective,
            rc.objective,
            100.0 * rel
        );
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
#[ignore]
fn qp_backend_timing() {
    const RUNS: usize = 30;
    for name in SCENARIOS {
        let c = case(name);
        for backend in [QpBackend::Clarabel, QpBackend::Ipm] {
            // QP_TIMING=ipm or =clarabel times one backend only (for a profiler).
            if std::env::var("QP_TIMING").is_ok_and(|v| v != format!("{backend:?}").to_lowercase())
            {
                continue;
            }
            let mut planner = None;
            let (mut plan_ms, mut qp_ms) = (Vec::new(), Vec::new());
            let (mut sub_us, mut it_us) = (Vec::new(), Vec::new());
            let mut last = None;
            for _ in 0..RUNS {
                let r = plan(&c, backend, &mut planner);
                let qp = r.qp_time.as_secs_f64() * 1e6;
                plan_ms.push(r.solve_time.as_secs_f64() * 1e3);
                qp_ms.push(qp * 1e-3);
                sub_us.push(qp / r.iterations.max(1) as f64);
                it_us.push(qp / r.qp_iterations.max(1) as f64);
                last = Some(r);
            }
            let r = last.expect("runs");
            println!(
                "{name:15} {backend:?}: plan {:.2} ms, qp {:.2} ms, per subproblem {:.0} us, per interior-point iteration {:.1} us (medians of {RUNS}); J {:.4} scp {} qp iterations {} status {:?}",
                median(&mut plan_ms),
                median(&mut qp_ms),
                median(&mut sub_us),
                median(&mut it_us),
                r.objective,
                r.iterations,
                r.qp_iterations,
                r.status
            );
        }
    }
}
