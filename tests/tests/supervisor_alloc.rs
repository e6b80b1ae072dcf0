//! The safety supervisor's step allocates nothing, whether it intervenes or not (issue 15):
//! a counting global allocator around 5 000 steps over static obstacles, a candidate and a
//! coordinated-turn track, with and without an MPC prediction; only this thread's allocations
//! count (`alloc_count::counted`: the harness's own threads allocate on their own schedule).
use controller::alloc_count::{counted, CountingAlloc};
use controller::mpc::PredictedPoint;
use controller::path::TrackedPath;
use controller::supervisor::{Supervisor, SupervisorInput};
use ipc_types::{Actuation, MotionModel, SupervisorReason, Track, TrackList, TruckState};

#[global_allocator]
static A: CountingAlloc = CountingAlloc;

fn params() -> config::Params {
    config::load_scenario(&tests::scenario("straight"))
        .unwrap()
        .params
}

#[test]
fn the_supervisor_step_allocates_nothing_intervening_or_not() {
    let p = params();
    let map = tests::map_of(&[
        (26.0, 0.0, 6.0),
        (10.0, 9.0, 2.0),
        (40.0, -7.0, 3.0),
        (15.0, -4.5, 1.0),
    ]);
    let mut tracks = TrackList::default();
    tracks.tracks[0] = Track {
        x: 20.0,
        y: 12.0,
        heading: -1.2,
        speed: 2.0,
        turn_rate: 0.1,
        radius: 1.0,
        age_s: 2.0,
        id: 1,
        model: MotionModel::CoordinatedTurn,
    };
    tracks.count = 1;
    let mut sup = Supervisor::new(&p);
    let mut pred = [PredictedPoint::default(); 41];
    let path = TrackedPath::default();
    let mut stops = 0;
    let n = counted(|| {
        for k in 0..5000 {
            // Odd steps: standing past every obstacle (releases a held stop); even steps: driving
            // towards them at 1-7 m/s.
            let (x, v) = if k % 2 == 1 {
                (60.0, 0.05)
            } else {
                ((k % 100) as f64 * 0.2, 1.0 + (k % 7) as f64)
            };
            let s = TruckState {
                x,
                v,
                ..Default::default()
            };
            tests::straight_prediction(&s, v, &mut pred);
            let inp = SupervisorInput {
                x,
                y: 0.0,
                heading: 0.0,
                speed: v,
                curvature: 0.0,
                prediction: if k % 3 == 0 { &[] } else { &pred },
                mpc_step_s: 0.1,
                path: &path,
                map: &map,
                tracks: &tracks,
            };
            let mut cmd = Actuation {
                vref_mps: v,
                ..Default::default()
            };
            if sup.step(&inp, |f| f(12.0, 1.0, 0.8), &mut cmd) != SupervisorReason::None {
                stops += 1;
            }
        }
    });
    assert!(stops > 100, "the intervening path ran {stops} times");
    assert!(stops < 2500, "and the clear one too");
    assert_eq!(n, 0, "{n} allocations in 5000 supervisor steps");
}
