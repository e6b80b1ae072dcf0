//! `Plant::advance` and `Plant::fill_truth` allocate nothing after `Plant::new` (counting global
//! allocator). Only the test thread's allocations count: the test harness's own threads allocate
//! on their own schedule (that made this test fail once under load).

mod common;

use ipc_types::alloc_count::{counted, CountingAlloc};
use ipc_types::{Actuation, SensorFrame, Truth};
use plant_sim::Plant;

#[global_allocator]
static A: CountingAlloc = CountingAlloc;

#[test]
fn thousand_ticks_allocate_nothing() {
    // Obstacles in view of the radar (sorting), clutter, every fault, missing commands.
    let l = common::scenario(
        r#"
[sensors.faults]
radar_clutter_probability = 0.5
gps_dropout_start_s = 3.0
gps_dropout_duration_s = 1.0
gps_jump_at_s = 6.0
gps_jump_m = 5.0
nan_at_s = 8.0

[[static_obstacle]]
x = 40.0
y = 8.0
radius = 2.0

[[static_obstacle]]
x = 60.0
y = -6.0
radius = 3.0

[[moving_obstacle]]
x = 70.0
y = 20.0
heading = -1.5
speed = 2.0
radius = 1.0
model = "coordinated_turn"
turn_rate = 0.02
"#,
    );
    let mut plant = Plant::new(&l.scenario, &l.params).unwrap();
    let mut frame = SensorFrame::default();
    let mut truth = Truth::default();
    let cmd = Actuation {
        vref_mps: 4.0,
        curvature_demand_1pm: 0.01,
        ..Default::default()
    };
    plant.initial_frame(&mut frame);
    let mut detections = 0u64;
    let n = counted(|| {
        for k in 0..1000u32 {
            let c = (k % 97 != 0).then_some(&cmd);
            plant.advance(c, &mut frame);
            plant.fill_truth(&mut truth);
            detections += frame.radar.count as u64;
        }
    });
    assert_eq!(n, 0, "allocations in 1000 ticks");
    assert!(detections > 100, "the radar saw things ({detections})");
    // The counter does count.
    let mut len = 0;
    let n = counted(|| len = std::hint::black_box(vec![1u8; 16]).len());
    assert!(n > 0 && len == 16);
}
