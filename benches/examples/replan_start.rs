//! How far the planner's re-plans start from the truck's steering (issue 15, "a re-plan starts
//! from a state the truck can follow"): runs scenarios in process (plant, controller and planner
//! in one loop, lockstep, deterministic: the same loop as the deadline report's recording) and,
//! for every new path after the first, compares the path's first curvature with the curvature
//! the truck had when it asked (`PlanRequest::ego.curvature`).
//!
//! Per run it prints the outcome, the end time, collisions, supervisor interventions, re-plans
//! (new paths after the first), how many of them start more than 0.05 and 0.1 1/m from the
//! truck's curvature, and the largest excess over the steering-rate envelope: for each published
//! piece i (curvature held from point i to point i + 1), `|c_i − c_truck| − κ̇ · t_mid,i` with
//! `t_mid,i` the piece's mid time (the curvature a ramp at the rate limit reaches on average
//! over the piece), over the path's first 3 s. `REPLAN_DETAIL=1` prints every re-plan.
//!
//! `cargo run --release -p benches --example replan_start -- [SCENARIO...] [--seeds 1-3]
//! [--methods auto,2]` (default: the nine moving-obstacle scenarios and two_obstacles, seeds
//! 1–3, methods auto and 2).
use controller::tick::{ControllerCore, TickOutput};
use ipc_types::{PathMsg, PathStatus, ReplanReason, SensorFrame};
use planner::HighLevelPlanner;
use plant_sim::Plant;

const DEFAULT_SCENARIOS: [&str; 10] = [
    "crossing_left",
    "crossing_right",
    "oncoming",
    "cut_in",
    "method1",
    "method2",
    "method3",
    "method4",
    "busy_road",
    "two_obstacles",
];

#[derive(Default)]
struct Tally {
    runs: usize,
    goals: usize,
    collisions: u32,
    interventions: u32,
    replans: usize,
    over_005: usize,
    over_01: usize,
    over_envelope: usize,
    goal_time_sum: f64,
}

fn run(name: &str, seed: u64, method: &str, detail: bool, tally: &mut Tally) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(format!("{name}.toml"));
    let mut loaded = config::load_scenario(&path).expect("scenario");
    loaded.params.planner.time_budget_ms = 1e7; // deterministic, as in lockstep runs
    loaded.scenario.seed = seed;
    loaded.params.controller.moving_obstacle_method = method.parse().expect("method");
    let rate = loaded.params.vehicle.max_curvature_rate_1pms;
    let mut plant = Plant::new(&loaded.scenario, &loaded.params).expect("plant");
    let mut core = ControllerCore::new(&loaded, true).expect("controller");
    let mut planner = HighLevelPlanner::new(&loaded.params, &loaded.scenario.map).expect("planner");
    let mut frame = SensorFrame::default();
    let mut out: Box<TickOutput> = Box::default();
    let mut current: Box<PathMsg> = Box::default();
    let mut have_current = false;
    let mut new_paths = 0usize;
    let (mut replans, mut o005, mut o01, mut oenv) = (0usize, 0usize, 0usize, 0usize);
    let mut worst_env: f64 = 0.0;
    plant.initial_frame(&mut frame);
    loop {
        core.step(&frame, &mut out);
        if out.request_ready {
            let mut ans: Box<PathMsg> = Box::default();
            planner.handle_request(&out.request, have_current.then_some(&*current), &mut ans);
            if ans.status == PathStatus::NewPath {
                *current = *ans;
                have_current = true;
                new_paths += 1;
                let pts = ans.points();
                if new_paths > 1 && pts.len() >= 2 {
                    replans += 1;
                    let c0 = out.request.ego.curvature;
                    let d0 = (pts[0].curvature - c0).abs();
                    let mut env: f64 = f64::NEG_INFINITY;
                    for w in pts.windows(2) {
                        if w[0].t > 3.0 {
                            break;
                        }
                        let tm = 0.5 * (w[0].t + w[1].t);
                        env = env.max((w[0].curvature - c0).abs() - rate * tm);
                    }
                    worst_env = worst_env.max(env);
                    o005 += usize::from(d0 > 0.05);
                    o01 += usize::from(d0 > 0.1);
                    oenv += usize::from(env > 0.01);
                    if detail {
                        let first_dir = pts
                            .iter()
                            .find(|p| p.speed.abs() > 1e-6)
                            .map_or(0.0, |p| p.speed.signum());
                        let reason = match out.request.reason {
                            ReplanReason::Initial => "initial",
                            ReplanReason::MapChanged => "map",
                            ReplanReason::OffPath => "off_path",
                            ReplanReason::Stuck => "stuck",
                        };
                        println!(
                            "  {name} s{seed} m{method} tick {} {reason}: v {:.2} c_truck {:+.3} \
                             c_path {:+.3} dir {:+} envelope {:+.3} at ({:.1}, {:.1})",
                            out.request.tick,
                            out.request.ego.pose.speed,
                            c0,
                            pts[0].curvature,
                            first_dir,
                            env,
                            out.request.ego.pose.x,
                            out.request.ego.pose.y
                        );
                    }
                }
            }
            core.on_path(&ans);
        }
        if plant.advance(Some(&out.actuation), &mut frame) != ipc_types::Outcome::Running {
            break;
        }
    }
    let t_end = plant.sim_time_ns() as f64 * 1e-9;
    let outcome = plant.outcome();
    let interventions = core.supervisor().state().interventions;
    println!(
        "{name} seed {seed} method {method}: {outcome:?} at {t_end:.1} s, collisions {}, \
         supervisor {interventions}, re-plans {replans}, start > 0.05: {o005}, > 0.1: {o01}, \
         envelope exceeded: {oenv} (worst {worst_env:+.3} 1/m)",
        plant.collisions()
    );
    tally.runs += 1;
    if outcome == ipc_types::Outcome::GoalReached {
        tally.goals += 1;
        tally.goal_time_sum += t_end;
    }
    tally.collisions += plant.collisions();
    tally.interventions += interventions;
    tally.replans += replans;
    tally.over_005 += o005;
    tally.over_01 += o01;
    tally.over_envelope += oenv;
}

fn range(s: &str) -> Vec<u64> {
    let mut v = Vec::new();
    for part in s.split(',') {
        match part.split_once('-') {
            Some((a, b)) => v.extend(a.parse::<u64>().unwrap()..=b.parse::<u64>().unwrap()),
            None => v.push(part.parse().unwrap()),
        }
    }
    v
}

fn main() {
    let mut names: Vec<String> = Vec::new();
    let mut seeds = vec![1, 2, 3];
    let mut methods: Vec<String> = vec!["auto".into(), "2".into()];
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--seeds" => seeds = range(&args.next().expect("--seeds 1-3")),
            "--methods" => {
                methods = args
                    .next()
                    .expect("--methods auto,2")
                    .split(',')
                    .map(String::from)
                    .collect()
            }
            _ => names.push(a),
        }
    }
    if names.is_empty() {
        names = DEFAULT_SCENARIOS.iter().map(|s| s.to_string()).collect();
    }
    let detail = std::env::var("REPLAN_DETAIL").is_ok_and(|v| v == "1");
    let mut tally = Tally::default();
    for name in &names {
        for &seed in &seeds {
            for m in &methods {
                run(name, seed, m, detail, &mut tally);
            }
        }
    }
    println!(
        "total: {} runs, {} goal_reached (mean time to goal {:.2} s), {} collisions, {} \
         supervisor interventions; {} re-plans after the first, {} start > 0.05 1/m and {} > \
         0.1 1/m from the truck's curvature, {} exceed the steering-rate envelope by > 0.01 1/m",
        tally.runs,
        tally.goals,
        tally.goal_time_sum / tally.goals.max(1) as f64,
        tally.collisions,
        tally.interventions,
        tally.replans,
        tally.over_005,
        tally.over_01,
        tally.over_envelope
    );
}
