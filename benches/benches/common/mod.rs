//! Closed-loop recording shared by the benches that replay shipped scenarios
//! (`deadline_report`, `qp_peers`): plant, controller and planner in one process, lockstep,
//! deterministic (the planner's time budget is lifted, as in lockstep runs).
use controller::tick::{ControllerCore, TickOutput};
use ipc_types::{PathMsg, PathStatus, SensorFrame};
use planner::HighLevelPlanner;
use plant_sim::Plant;

/// One closed-loop run of a scenario: its set-up, every sensor frame the controller saw, and
/// the planner's answers.
pub struct Recording {
    pub loaded: config::Loaded,
    pub frames: Vec<SensorFrame>,
    /// (tick at which the answer is handed over, answer)
    pub answers: Vec<(u64, Box<PathMsg>)>,
}

/// Runs `scenarios/NAME.toml` to its end (under `method` instead of its own moving-obstacle
/// method when given) and records it.
pub fn record(name: &str, method: Option<config::MovingObstacleMethod>) -> Recording {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(format!("{name}.toml"));
    let mut loaded = config::load_scenario(&path).expect("scenario");
    loaded.params.planner.time_budget_ms = 1e7; // deterministic, as in lockstep runs
    if let Some(m) = method {
        loaded.params.controller.moving_obstacle_method = m;
    }
    let mut plant = Plant::new(&loaded.scenario, &loaded.params).expect("plant");
    let mut core = ControllerCore::new(&loaded, true).expect("controller");
    let mut planner = HighLevelPlanner::new(&loaded.params, &loaded.scenario.map).expect("planner");
    let mut frame = SensorFrame::default();
    let mut out: Box<TickOutput> = Box::default();
    let mut current: Box<PathMsg> = Box::default();
    let mut have_current = false;
    let mut frames = Vec::new();
    let mut answers = Vec::new();
    plant.initial_frame(&mut frame);
    loop {
        frames.push(frame);
        core.step(&frame, &mut out);
        if out.request_ready {
            let mut ans: Box<PathMsg> = Box::default();
            planner.handle_request(&out.request, have_current.then_some(&*current), &mut ans);
            if ans.status == PathStatus::NewPath {
                *current = *ans;
                have_current = true;
            }
            core.on_path(&ans);
            answers.push((frame.tick, ans));
        }
        if plant.advance(Some(&out.actuation), &mut frame) != ipc_types::Outcome::Running {
            break;
        }
    }
    Recording {
        loaded,
        frames,
        answers,
    }
}
