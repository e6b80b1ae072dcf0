//! Proves `LowLevelMpc::step` allocation-free: a counting global allocator around 10 000 warm
//! ticks of a closed loop (test-only 7-state simulation) with 10 static and 3 moving obstacles,
//! so obstacle rows, method selection (`auto`), fallbacks and stops are all exercised; more than
//! 90 % of the counted ticks must end `Solved`.
#![allow(clippy::needless_range_loop)]

mod mpc_common;
use controller::alloc_count::{allocations, CountingAlloc};
use controller::mpc::model::{ix, Input, State, TruckModel};
use controller::mpc::obstacles::predict;
use controller::mpc::{LowLevelMpc, MpcInput, MpcOutput};
use ipc_types::{EgoEstimate, MapObstacle, MapSnapshot, Pose, Track, TrackList};
use mpc_common::*;
use std::f64::consts::FRAC_PI_2;

// The workspace's counting allocator (ipc_types::alloc_count, re-exported as controller::alloc_count); one #[test] in this file.
#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "10 000 ticks are slow in debug; run with --release"
)]
fn ten_thousand_warm_ticks_allocate_nothing() {
    let p = params("[controller]\nkind = \"mpc\"\nmoving_obstacle_method = \"auto\"");
    let mut mpc = LowLevelMpc::new(&p).unwrap();
    let model = TruckModel::new(&p.vehicle);
    let dt = 1.0 / p.controller.rate_hz;
    let path = straight_path(200.0, 8.0, 0.0);
    let mut map = MapSnapshot::default();
    // 10 static obstacles beside the path (some close enough to constrain).
    for i in 0..10 {
        let side = if i % 2 == 0 { 1.0 } else { -1.0 };
        map.obstacles[i] = MapObstacle {
            x: 20.0 + 17.0 * i as f64,
            y: side * (4.6 + 0.3 * (i % 3) as f64),
            radius: 1.0,
            id: i as u32,
            hits: 4,
        };
    }
    map.count = 10;
    map.version = 1;
    let movers = [
        cv_track(1, 60.0, 22.0, -FRAC_PI_2, 2.5, 1.0),
        cv_track(2, 120.0, -25.0, FRAC_PI_2, 3.0, 1.0),
        cv_track(3, 190.0, 1.5, std::f64::consts::PI, 2.0, 1.0),
    ];
    let mut x = State::from([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let mut out = MpcOutput::default();
    let mut tracks = TrackList::default();
    let mut lap_t0 = 0.0;
    let warm = 300;
    let total = warm + 10_000;
    let mut solved = 0u32;
    let mut with_methods = 0u32;
    let mut a0 = 0;
    for tick in 0..total {
        if tick == warm {
            a0 = allocations();
        }
        let t = tick as f64 * dt;
        // A new lap when the end is reached (the loop keeps running from the start).
        if x[ix::X] > 198.0 || t - lap_t0 > 60.0 {
            x = State::from([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
            lap_t0 = t;
        }
        tracks.count = 0;
        for (i, m) in movers.iter().enumerate() {
            let (px, py, ph) = predict(m, t - lap_t0);
            tracks.tracks[i] = Track {
                x: px,
                y: py,
                heading: ph,
                ..*m
            };
            tracks.count += 1;
        }
        let input = MpcInput {
            estimate: EgoEstimate {
                pose: Pose {
                    x: x[ix::X],
                    y: x[ix::Y],
                    heading: x[ix::PSI],
                    speed: x[ix::V],
                },
                curvature: x[ix::C],
                ..Default::default()
            },
            path: &path,
            map: &map,
            tracks: &tracks,
            tick: tick as u64,
            time_s: t,
        };
        mpc.step(&input, &mut out);
        if tick >= warm && out.status == controller::mpc::MpcStatus::Solved {
            solved += 1;
        }
        if out.methods[..out.method_count]
            .iter()
            .any(|m| m.method.is_some())
        {
            with_methods += 1;
        }
        let a = out.actuation;
        let u = Input::from([a.vref_mps, a.curvature_demand_1pm, a.brake_demand_mps2]);
        x = model.integrate_plant(&x, &u, dt, 2);
    }
    let n = allocations() - a0;
    eprintln!(
        "allocations in 10 000 ticks: {n}; solved {solved}, ticks with a method {with_methods}"
    );
    assert_eq!(n, 0);
    // The count means something only if the QP path ran: most ticks end solved, not on the
    // fallback or the stop (issue 20).
    assert!(
        solved > 9_000,
        "the MPC solved {solved} of the 10 000 counted ticks"
    );
    assert!(
        with_methods > 100,
        "moving-obstacle methods were not exercised"
    );
}
