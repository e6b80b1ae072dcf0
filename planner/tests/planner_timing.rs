//! Prints where the planner's time goes (run with --release -- --ignored --nocapture).
//! `time_breakdown` reads optional overrides from the environment: P_IL (interval_length_m),
//! P_MINN (min_intervals), P_IT (scp_max_iterations), P_HB (heading_bins), P_TR (trust_region_m),
//! P_BUDGET (time_budget_ms). `one_trace` (scenario from SCEN, default one_obstacle) reads P_IT
//! (default 40), P_IL and P_TR.
use ipc_types::msg::{MapObstacle, PathMsg, Pose};
use planner::*;
use std::path::PathBuf;

#[test]
#[ignore = "diagnostic: prints the time breakdown"]
fn time_breakdown() {
    for name in [
        "free_space",
        "one_obstacle",
        "two_obstacles",
        "narrow_passage",
        "u_turn",
        "parking_lot",
    ] {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"));
        let l = config::load_scenario(&p).unwrap();
        let s = &l.scenario;
        let obs: Vec<MapObstacle> = s
            .static_obstacles
            .iter()
            .map(|o| MapObstacle {
                x: o.x,
                y: o.y,
                radius: o.radius,
                id: 0,
                hits: 1,
            })
            .collect();
        let start = Pose {
            x: s.start.x,
            y: s.start.y,
            heading: s.start.heading,
            speed: s.start.speed,
        };
        let goal = Pose {
            x: s.goal.x,
            y: s.goal.y,
            heading: s.goal.heading,
            speed: s.goal.speed,
        };
        let mut params = l.params.clone();
        {
            let ev = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
            if let Some(v) = ev("P_IL") {
                params.planner.interval_length_m = v;
            }
            if let Some(v) = ev("P_MINN") {
                params.planner.min_intervals = v as _;
            }
            if let Some(v) = ev("P_IT") {
                params.planner.scp_max_iterations = v as _;
            }
            if let Some(v) = ev("P_HB") {
                params.planner.heading_bins = v as _;
            }
            if let Some(v) = ev("P_TR") {
                params.planner.trust_region_m = v;
            }
            if let Some(v) = ev("P_BUDGET") {
                params.planner.time_budget_ms = v;
            }
        }
        let mut planner = HighLevelPlanner::new(&params, &s.map).unwrap();
        let mut out = Box::<PathMsg>::default();
        let mut reps: Vec<PlanReport> = (0..7)
            .map(|_| planner.plan(&start, &goal, &obs, &mut out))
            .collect();
        reps.sort_by_key(|r| r.solve_time);
        let r = reps[3];
        let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
        println!(
            "{name:15} median total {:6.1} ms (min {:6.1}) search {:5.1} qp {:6.1} build {:5.1} it {:2} N {:2} J {:.2} (warm {:.2}) step {:.1e} kkt {:.1e} viol {:.1e} conv {}",
            ms(r.solve_time),
            ms(reps[0].solve_time),
            ms(r.search_time),
            ms(r.qp_time),
            ms(r.build_time),
            r.iterations,
            r.intervals,
            r.objective,
            r.warm_objective,
            r.step_norm,
            r.kkt_residual,
            r.violation,
            r.converged
        );
    }
}

#[test]
#[ignore = "diagnostic: search timing"]
fn search_timing() {
    for name in [
        "free_space",
        "one_obstacle",
        "narrow_passage",
        "parking_lot",
    ] {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"));
        let l = config::load_scenario(&p).unwrap();
        let s = &l.scenario;
        let obs: Vec<_> = s
            .static_obstacles
            .iter()
            .map(|o| collision::Circle {
                x: o.x,
                y: o.y,
                r: o.radius,
            })
            .collect();
        let start = Pose {
            x: s.start.x,
            y: s.start.y,
            heading: s.start.heading,
            speed: s.start.speed,
        };
        let goal = Pose {
            x: s.goal.x,
            y: s.goal.y,
            heading: s.goal.heading,
            speed: s.goal.speed,
        };
        let mut planner = HighLevelPlanner::new(&l.params, &s.map).unwrap();
        let far = std::time::Instant::now() + std::time::Duration::from_secs(10);
        let t = std::time::Instant::now();
        for _ in 0..10 {
            let _ = planner
                .warm_start(&start, 0.0, &goal, &obs, 1.0, None, far)
                .unwrap();
        }
        println!(
            "{name}: warm start {:.2} ms",
            t.elapsed().as_secs_f64() * 100.0
        );
    }
}

#[test]
#[ignore = "diagnostic"]
fn one_trace() {
    let name = std::env::var("SCEN").unwrap_or("one_obstacle".into());
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"));
    let l = config::load_scenario(&p).unwrap();
    let mut params = l.params.clone();
    params.planner.time_budget_ms = 10000.0;
    let ev = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    params.planner.scp_max_iterations = ev("P_IT").map_or(40, |v| v as _);
    if let Some(v) = ev("P_IL") {
        params.planner.interval_length_m = v;
    }
    if let Some(v) = ev("P_TR") {
        params.planner.trust_region_m = v;
    }
    let r = plan_offline(&l.scenario, &params).unwrap().report;
    println!("{r:?}");
}

#[test]
#[ignore = "diagnostic"]
fn warm_stats() {
    for name in [
        "free_space",
        "one_obstacle",
        "two_obstacles",
        "narrow_passage",
        "u_turn",
        "parking_lot",
    ] {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"));
        let l = config::load_scenario(&p).unwrap();
        let s = &l.scenario;
        let obs: Vec<_> = s
            .static_obstacles
            .iter()
            .map(|o| collision::Circle {
                x: o.x,
                y: o.y,
                r: o.radius,
            })
            .collect();
        let start = Pose {
            x: s.start.x,
            y: s.start.y,
            heading: s.start.heading,
            speed: s.start.speed,
        };
        let goal = Pose {
            x: s.goal.x,
            y: s.goal.y,
            heading: s.goal.heading,
            speed: s.goal.speed,
        };
        let mut planner = HighLevelPlanner::new(&l.params, &s.map).unwrap();
        let far = std::time::Instant::now() + std::time::Duration::from_secs(10);
        let (w, timed) = planner
            .warm_start(&start, 0.0, &goal, &obs, 1.0, None, far)
            .unwrap();
        let len: f64 = timed
            .windows(2)
            .map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y))
            .sum();
        let stops = timed.iter().filter(|t| t.v == 0.0).count();
        let vmax = timed.iter().map(|t| t.v.abs()).fold(0.0, f64::max);
        let steer: f64 = w.inputs.iter().map(|u| u[1] * u[1] * w.h).sum();
        let rate: f64 = w
            .inputs
            .windows(2)
            .map(|u| (u[1][1] - u[0][1]).powi(2) / w.h)
            .sum();
        println!("{name:15} L {len:.1} T {:.1} stops {stops} vmax {vmax:.2} steer {steer:.2} rate-term {rate:.2} J {:.2}", w.duration(), scp::objective(&w, planner.ocp_settings()));
    }
}
