//! The whole controller tick (estimator + plan-request logic + path following + command
//! limits) allocates nothing over 10 000 warm ticks, driven in-process by the real plant with
//! radar targets, clutter and faults on, under each controller (the default MPC, then pure
//! pursuit, set explicitly). The planner's answers are produced in-process too.
use controller::alloc_count::{allocations, CountingAlloc};
use controller::baseline::straight_path;
use controller::tick::{ControllerCore, TickOutput};
use ipc_types::{PathMsg, SensorFrame};
use plant_sim::Plant;

#[global_allocator]
static A: CountingAlloc = CountingAlloc;

#[test]
fn controller_tick_allocates_nothing_after_warm_up() {
    for kind in [
        config::ControllerKind::Mpc,
        config::ControllerKind::PurePursuit,
    ] {
        ticks_allocate_nothing(kind);
    }
}

fn ticks_allocate_nothing(kind: config::ControllerKind) {
    let mut loaded = config::load_scenario(&tests::scenario("estimation")).unwrap();
    loaded.params.controller.kind = kind;
    loaded.scenario.duration_s = 1e6;
    loaded.params.sensors.faults.radar_clutter_probability = 0.05;
    loaded.params.sensors.faults.gps_jump_at_s = 30.0;
    loaded.params.sensors.faults.gps_jump_m = 20.0;
    let mut plant = Plant::new(&loaded.scenario, &loaded.params).unwrap();
    let mut core = ControllerCore::new(&loaded, true).unwrap();
    let mut frame: Box<SensorFrame> = Box::default();
    let mut out: Box<TickOutput> = Box::default();
    let mut answer: Box<PathMsg> = Box::default();
    plant.initial_frame(&mut frame);
    let warm = 200;
    let ticks = 10_000 + warm;
    let mut counted = 0u64;
    let mut requests = 0;
    let mut predicted = 0u64;
    for k in 0..ticks {
        let a0 = allocations();
        core.step(&frame, &mut out);
        if out.request_ready {
            // The planner's side, outside the counted region.
            let a1 = allocations();
            requests += 1;
            let r = &out.request;
            straight_path(&r.ego.pose, &r.goal, 6.0, 0.5, &mut answer);
            answer.request_id = r.request_id;
            answer.effective_tick = r.effective_tick;
            core.on_path(&answer);
            if k >= warm {
                counted += a1 - a0;
            }
        } else if k >= warm {
            counted += allocations() - a0;
        }
        predicted += u64::from(out.state.prediction.count > 0);
        plant.advance(Some(&out.actuation), &mut frame);
    }
    assert!(requests >= 1);
    // The published state carries the MPC's prediction, and only the MPC's.
    match kind {
        config::ControllerKind::Mpc => assert!(predicted * 2 > ticks, "{predicted} of {ticks}"),
        config::ControllerKind::PurePursuit => assert_eq!(predicted, 0),
    }
    assert_eq!(
        counted, 0,
        "{kind:?}: the controller tick allocated {counted} times in 10 000 ticks"
    );
}
