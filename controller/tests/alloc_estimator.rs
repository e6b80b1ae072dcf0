//! Allocation-free hot path: a counting global allocator around 10 000 warm ticks of the
//! combined estimator (EKF + map generation + tracking, with clutter, moving obstacles and a
//! horizon prediction per track). Its own test binary (one global allocator), one test.

use controller::alloc_count::{allocations, CountingAlloc};

use controller::estimator::testsim::{
    default_loaded, speed_control, SimObstacle, SimTruck, TruthSim,
};
use controller::estimator::tracker::predict_horizon;
use controller::estimator::{Estimator, EstimatorOutput, EstimatorSetup};

// The workspace's counting allocator (ipc_types::alloc_count, re-exported as controller::alloc_count); one #[test] in this file.
#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

#[test]
fn ten_thousand_warm_ticks_allocate_nothing() {
    const WARM: usize = 500;
    const TICKS: usize = 10_000;
    let loaded = default_loaded();
    let setup = EstimatorSetup::from_loaded(&loaded.params, &loaded.scenario);
    let mut sim = TruthSim::new(
        &loaded.params.sensors,
        loaded.scenario.map.frame(),
        SimTruck::default(),
        21,
    );
    sim.clutter_probability = 0.05;
    // The truck circles (radius 50 m around (0, 50)); obstacles inside and outside the circle
    // keep entering the radar's view, moving ones circle and cross.
    for k in 0..12 {
        let a = k as f64 * std::f64::consts::TAU / 12.0;
        let r = if k % 2 == 0 { 35.0 } else { 68.0 };
        sim.obstacles.push(SimObstacle::fixed(
            r * a.cos(),
            50.0 + r * a.sin(),
            1.0 + 0.3 * k as f64,
        ));
    }
    sim.obstacles.push(SimObstacle {
        x: 20.0,
        y: 50.0,
        heading: 0.0,
        speed: 3.0,
        turn_rate: 0.15,
        radius: 1.0,
    });
    sim.obstacles.push(SimObstacle {
        x: -40.0,
        y: 50.0,
        heading: 1.0,
        speed: 2.0,
        turn_rate: -0.1,
        radius: 1.5,
    });
    // Generated before counting: the simulator allocates, the estimator must not.
    let frames: Vec<_> = (0..WARM + TICKS)
        .map(|_| sim.tick(20_000_000, speed_control(sim.truck.v, 5.0, 1.0), 0.02))
        .collect();

    let mut est = Estimator::new(&setup).expect("estimator builds");
    let mut out = EstimatorOutput::default();
    let mut horizon = [(0.0, 0.0); 40];
    for f in &frames[..WARM] {
        est.step(f, &mut out);
    }
    let mut tracked_ticks = 0u32;
    let mut max_map = 0u32;
    let a0 = allocations();
    for f in &frames[WARM..] {
        est.step(f, &mut out);
        for t in out.tracks.tracks() {
            predict_horizon(t, 0.0, 0.1, &mut horizon);
        }
        tracked_ticks += (out.tracks.count > 0) as u32;
        max_map = max_map.max(out.map.count);
    }
    let allocs = allocations() - a0;
    println!(
        "allocations over {TICKS} ticks: {allocs}; map {max_map}, ticks with tracks {tracked_ticks}, {:?}",
        out.counters
    );
    // The run really exercised map generation and tracking.
    assert!(max_map >= 4, "map {max_map}");
    assert!(tracked_ticks > 1000, "tracks {tracked_ticks}");
    assert!(out.counters.candidates_expired > 0);
    assert_eq!(allocs, 0);
}
