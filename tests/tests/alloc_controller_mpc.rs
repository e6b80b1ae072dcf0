//! The whole controller tick with the MPC driving (issue 20): `ControllerCore::step` allocates
//! nothing over more than 10 000 ticks of `busy_road` (10 static and 3 moving obstacles, radar
//! discovery, re-plans), and the MPC really solved those ticks — more than 90 % of them end with
//! `MpcStatus::Solved`, so the count cannot hold on the fallback or the stop alone.
//!
//! In process and lockstep, with the real plant (`plant_sim::Plant`: sensors, radar, truth) and
//! the real high-level planner answering every request (`HighLevelPlanner::handle_request`, as
//! the planner process does); only `core.step` is inside the count, on this thread only
//! (`alloc_count::counted`). A run of `busy_road` lasts about 2 000 ticks, so the test drives
//! laps: the scenario at seeds 7, 1, 2, … with a fresh plant, controller and planner each, until
//! 10 000 ticks are counted. Every tick of a lap is counted from its first `step` (the
//! construction, which may allocate, is not a tick).
use controller::alloc_count::{counted, CountingAlloc};
use controller::mpc::MpcStatus;
use controller::tick::{ControllerCore, TickOutput};
use ipc_types::{Outcome, PathMsg, PathStatus, SensorFrame};
use planner::HighLevelPlanner;
use plant_sim::Plant;

#[global_allocator]
static A: CountingAlloc = CountingAlloc;

/// Ticks to count in all.
const TICKS: u64 = 10_000;
/// Seeds of the laps, in order (7 is busy_road's own).
const SEEDS: [u64; 12] = [7, 1, 2, 3, 4, 5, 6, 8, 9, 10, 11, 12];

#[derive(Default, Debug)]
struct Tally {
    ticks: u64,
    allocations: u64,
    /// Ticks whose MPC step ended `Solved`.
    solved: u64,
    /// Ticks the MPC drove (solved, fallback or stop).
    mpc_ticks: u64,
    /// Ticks whose published state carries a prediction.
    predicted: u64,
    /// Ticks with a moving-obstacle method engaged.
    method_ticks: u64,
    /// Ticks whose map held at least one static obstacle.
    mapped_ticks: u64,
    requests: u64,
    new_paths: u64,
    laps: u64,
    goals: u64,
}

fn lap(seed: u64, t: &mut Tally) {
    let mut loaded = config::load_scenario(&tests::scenario("busy_road")).unwrap();
    loaded.scenario.seed = seed;
    // Lockstep: the planner is bounded by iterations, not by wall time.
    loaded.params.planner.time_budget_ms = 1e7;
    assert_eq!(loaded.params.controller.kind, config::ControllerKind::Mpc);
    let mut plant = Plant::new(&loaded.scenario, &loaded.params).unwrap();
    let mut core = ControllerCore::new(&loaded, true).unwrap();
    let mut planner = HighLevelPlanner::new(&loaded.params, &loaded.scenario.map).unwrap();
    let mut frame: Box<SensorFrame> = Box::default();
    let mut out: Box<TickOutput> = Box::default();
    let mut answer: Box<PathMsg> = Box::default();
    let mut current: Box<PathMsg> = Box::default();
    let mut have_current = false;
    plant.initial_frame(&mut frame);
    loop {
        t.allocations += counted(|| {
            core.step(&frame, &mut out);
        });
        t.ticks += 1;
        // The published state's prediction is the MPC's of this tick, empty without one.
        let p = &out.state.prediction;
        let want = core
            .mpc_output()
            .map_or(&[][..], |m| &m.predicted[..m.predicted_len]);
        assert_eq!(p.count as usize, want.len(), "tick {}", out.state.tick);
        for (a, b) in p.points().iter().zip(want) {
            assert_eq!(
                (a.x, a.y, a.heading, a.speed),
                (b.x, b.y, b.heading, b.speed)
            );
        }
        if let Some(q) = p.points().first() {
            t.predicted += 1;
            assert_eq!(p.step_s, loaded.params.controller.mpc.sample_time_s);
            // Step 0 is now: the estimate the MPC started from.
            let e = &out.state.estimate.pose;
            assert!(
                (q.x - e.x).abs() < 1e-6 && (q.y - e.y).abs() < 1e-6,
                "tick {}: {q:?} against {e:?}",
                out.state.tick
            );
        }
        if let Some(m) = core.mpc_output() {
            t.mpc_ticks += 1;
            t.solved += u64::from(m.status == MpcStatus::Solved);
            t.method_ticks += u64::from(
                m.methods[..m.method_count]
                    .iter()
                    .any(|x| x.method.is_some()),
            );
        }
        t.mapped_ticks += u64::from(out.state.map_count > 0);
        if out.request_ready {
            // The planner's side, outside the count.
            t.requests += 1;
            *answer = PathMsg::default();
            planner.handle_request(&out.request, have_current.then_some(&*current), &mut answer);
            if answer.status == PathStatus::NewPath {
                *current = *answer;
                have_current = true;
                t.new_paths += 1;
            }
            core.on_path(&answer);
        }
        if plant.advance(Some(&out.actuation), &mut frame) != Outcome::Running {
            break;
        }
    }
    t.laps += 1;
    t.goals += u64::from(plant.outcome() == Outcome::GoalReached);
}

#[test]
fn the_controller_tick_with_the_mpc_allocates_nothing_and_the_mpc_solves() {
    let mut t = Tally::default();
    for seed in SEEDS {
        if t.ticks >= TICKS {
            break;
        }
        lap(seed, &mut t);
    }
    println!("{t:?}");
    assert!(
        t.ticks >= TICKS,
        "only {} ticks in {} laps",
        t.ticks,
        t.laps
    );
    assert_eq!(
        t.allocations, 0,
        "ControllerCore::step with the MPC allocated {} times in {} ticks",
        t.allocations, t.ticks
    );
    assert!(
        t.solved * 10 > t.ticks * 9,
        "the MPC solved {} of {} ticks ({} driven by it)",
        t.solved,
        t.ticks,
        t.mpc_ticks
    );
    // What the ticks exercised: static obstacles in the map, a moving-obstacle method, re-plans.
    assert!(t.mapped_ticks * 2 > t.ticks, "{t:?}");
    assert!(t.method_ticks > 100, "{t:?}");
    assert!(t.new_paths > t.laps, "no re-plan: {t:?}");
    assert!(t.predicted >= t.solved, "{t:?}");
}
