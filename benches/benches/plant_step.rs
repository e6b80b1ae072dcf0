//! One plant step: a whole control period of `Plant::advance` (20 RK4 sub-steps of 1 ms, world,
//! footprint clearance against every obstacle at each sub-step, the period's sensor samples),
//! and a single RK4 step of the truck model.
//!
//! `cargo bench -p benches --bench plant_step`

use criterion::{criterion_group, criterion_main, Criterion};
use ipc_types::{Actuation, SensorFrame, TruckState};
use plant_sim::{Inputs, Plant, TruckModel};
use std::hint::black_box;

const SCENARIO: &str = r#"
name = "bench"
seed = 7
duration_s = 1.0e9
[map]
x_min = -1000.0
x_max = 1000.0
y_min = -1000.0
y_max = 1000.0
[start]
x = 0.0
y = 0.0
heading = 0.0
speed = 5.0
[goal]
x = 900.0
y = 0.0
heading = 0.0
[sensors.faults]
radar_clutter_probability = 0.2
[[static_obstacle]]
x = 65.000
y = 50.000
radius = 2.0
[[static_obstacle]]
x = 45.962
y = 95.962
radius = 2.0
[[static_obstacle]]
x = 0.000
y = 115.000
radius = 2.0
[[static_obstacle]]
x = -45.962
y = 95.962
radius = 2.0
[[static_obstacle]]
x = -65.000
y = 50.000
radius = 2.0
[[static_obstacle]]
x = -45.962
y = 4.038
radius = 2.0
[[static_obstacle]]
x = -0.000
y = -15.000
radius = 2.0
[[static_obstacle]]
x = 45.962
y = 4.038
radius = 2.0
[[moving_obstacle]]
x = 60.0
y = 50.0
heading = 1.5708
speed = 2.0
radius = 1.0
model = "coordinated_turn"
turn_rate = 0.03333
"#;

fn bench(c: &mut Criterion) {
    let l = config::load_scenario_str(SCENARIO, "bench.toml").expect("bench scenario");
    let mut plant = Plant::new(&l.scenario, &l.params).expect("plant");
    let mut frame = SensorFrame::default();
    plant.initial_frame(&mut frame);
    let cmd = Actuation {
        vref_mps: 5.0,
        // A 50 m circle about (0, 50) inside a ring of obstacles, so that every radar scan
        // has objects to sort.
        curvature_demand_1pm: 0.02,
        ..Default::default()
    };
    c.bench_function("plant_advance_one_control_period", |b| {
        b.iter(|| black_box(plant.advance(Some(black_box(&cmd)), &mut frame)))
    });

    let model = TruckModel::new(&l.params.vehicle);
    let x = TruckState {
        v: 10.0,
        psi: 0.3,
        c: 0.02,
        e_i: 1.5,
        f_brake: 400.0,
        ..Default::default()
    };
    let u = Inputs {
        vref: 11.0,
        brake_demand: 0.1,
        curvature_demand: 0.03,
        ..Default::default()
    };
    c.bench_function("truck_model_rk4_step_1ms", |b| {
        b.iter(|| black_box(model.rk4_step(black_box(&x), black_box(&u), 1e-3)))
    });
    c.bench_function("truck_model_backward_euler_step_1ms", |b| {
        b.iter(|| black_box(model.backward_euler_step(black_box(&x), black_box(&u), 1e-3)))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
