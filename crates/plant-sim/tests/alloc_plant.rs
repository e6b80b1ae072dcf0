//! `Plant::advance` and `Plant::fill_truth` allocate nothing after `Plant::new` (counting global
//! allocator). Only the test thread's allocations count: the test harness's own threads allocate
//! on their own schedule (that made this test fail once under load).

mod common;

use ipc_types::{Actuation, SensorFrame, Truth};
use plant_sim::Plant;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);
thread_local! {
    static COUNT_HERE: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if COUNT_HERE.with(|c| c.get()) {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: as for `alloc` / `dealloc`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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
    COUNT_HERE.with(|c| c.set(true));

    let before = ALLOCS.load(Ordering::SeqCst);
    let mut detections = 0u64;
    for k in 0..1000u32 {
        let c = (k % 97 != 0).then_some(&cmd);
        plant.advance(c, &mut frame);
        plant.fill_truth(&mut truth);
        detections += frame.radar.count as u64;
    }
    let after = ALLOCS.load(Ordering::SeqCst);
    assert_eq!(after - before, 0, "allocations in 1000 ticks");
    assert!(detections > 100, "the radar saw things ({detections})");
    // The counter does count.
    let v = std::hint::black_box(vec![1u8; 16]);
    assert!(ALLOCS.load(Ordering::SeqCst) > after && v.len() == 16);
}
