//! Issue 19: the low-level MPC drives a path with two cusps (forward, reverse, forward) through
//! the real plant and estimator (in-process, lockstep), with an RTK-grade GPS (σ 0.02 m, as
//! `two_obstacles` carries). It stops at each cusp within 0.3 m, tracks the reverse segment
//! (an S-shaped 20 m reversing manoeuvre) within 0.2 m lateral RMS of the truth, reaches the
//! goal, and the whole controller tick allocates nothing (counted on the test's own thread).
//! While reversing, the MPC's prediction one second ahead (what the safety supervisor checks)
//! is where the truck really is one second later. The counting allocator is process-global, so
//! this is the only test of its binary.
use controller::alloc_count::{counted, CountingAlloc};
use controller::tick::{ControllerCore, TickOutput};
use ipc_types::{Outcome, PathMsg, PathPoint, PathStatus, SensorFrame, MAX_PATH_POINTS};
use plant_sim::Plant;

#[global_allocator]
static A: CountingAlloc = CountingAlloc;

/// One piece of the test path: travelled length, direction, cruise speed, and the curvature
/// as a function of the distance travelled in the piece.
struct Piece {
    len: f64,
    dir: f64,
    cruise: f64,
    kappa: fn(f64) -> f64,
}

/// A curvature ramp 0 → k over [a, a + r], held to b, back to 0 over [b, b + r].
fn bump(s: f64, a: f64, b: f64, r: f64, k: f64) -> f64 {
    if s < a || s > b + r {
        0.0
    } else if s < a + r {
        k * (s - a) / r
    } else if s <= b {
        k
    } else {
        k * (1.0 - (s - b) / r)
    }
}

/// Integrates the kinematics (2.5)–(2.7) along the pieces (ψ' = v κ: reversing, the heading
/// turns the other way for the same curvature) and writes a timed path with a trapezoidal
/// speed profile (0.8 m/s², standing at every cusp), points every 0.5 m of travel. Returns the
/// path and the indices of its cusps.
fn cusp_path() -> (PathMsg, Vec<usize>) {
    let pieces = [
        Piece {
            len: 20.0,
            dir: 1.0,
            cruise: 4.0,
            kappa: |_| 0.0,
        },
        Piece {
            len: 22.0,
            dir: -1.0,
            cruise: 2.0,
            kappa: |s| bump(s, 2.0, 10.0, 4.0, 0.08),
        },
        Piece {
            len: 28.0,
            dir: 1.0,
            cruise: 4.0,
            kappa: |s| bump(s, 2.0, 10.0, 4.0, 0.08),
        },
    ];
    let acc = 0.8;
    let mut p = PathMsg {
        status: PathStatus::NewPath,
        ..Default::default()
    };
    let (mut x, mut y, mut psi, mut t) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let mut n = 0;
    let mut cusps = Vec::new();
    let ds = 0.01;
    for (pi, pc) in pieces.iter().enumerate() {
        let speed = |s: f64| {
            pc.cruise
                .min((2.0 * acc * s).sqrt())
                .min((2.0 * acc * (pc.len - s).max(0.0)).sqrt())
        };
        let steps = (pc.len / ds).round() as usize;
        let every = (0.5 / ds).round() as usize;
        // The first point of a later piece is the previous piece's last (the cusp).
        let first = if pi == 0 { 0 } else { 1 };
        for j in 0..=steps {
            let s = j as f64 * ds;
            if j > 0 {
                let k = (pc.kappa)(s - 0.5 * ds);
                let v_mid = speed(s - 0.5 * ds).max(0.05);
                t += ds / v_mid;
                let h = psi + 0.5 * pc.dir * k * ds;
                x += pc.dir * h.cos() * ds;
                y += pc.dir * h.sin() * ds;
                psi += pc.dir * k * ds;
            }
            if j >= first && (j % every == 0 || j == steps) && n < MAX_PATH_POINTS {
                let v = speed(s);
                p.points[n] = PathPoint {
                    t,
                    x,
                    y,
                    heading: psi,
                    speed: if j == steps { 0.0 } else { pc.dir * v },
                    curvature: (pc.kappa)(s),
                };
                n += 1;
            }
        }
        if pi + 1 < pieces.len() {
            cusps.push(n - 1);
        }
    }
    p.count = n as u32;
    (p, cusps)
}

#[test]
fn mpc_stops_at_both_cusps_tracks_the_reverse_segment_and_allocates_nothing() {
    let (path, cusps) = cusp_path();
    let end = path.points[path.count as usize - 1];
    let text = format!(
        "name = \"cusps\"\nseed = 5\nduration_s = 120.0\n[map]\nx_min = -40.0\nx_max = 80.0\n\
         y_min = -40.0\ny_max = 40.0\n[start]\nx = 0.0\ny = 0.0\nheading = 0.0\nspeed = 0.0\n\
         [goal]\nx = {}\ny = {}\nheading = {}\nspeed = 0.0\n[controller]\nkind = \"mpc\"\n\
         [sensors.gps]\nposition_std_m = 0.02\n",
        end.x, end.y, end.heading
    );
    let loaded = config::load_scenario_str(&text, "cusps.toml").unwrap_or_else(|e| panic!("{e}"));
    let mut plant = Plant::new(&loaded.scenario, &loaded.params).unwrap();
    let mut core = ControllerCore::new(&loaded, true).unwrap();
    let mut frame: Box<SensorFrame> = Box::default();
    let mut out: Box<TickOutput> = Box::default();
    let mut answer: Box<PathMsg> = Box::default();
    plant.initial_frame(&mut frame);

    let pts = &path.points[..path.count as usize];
    let cusp_a = pts[cusps[0]];
    let cusp_b = pts[cusps[1]];
    // Lateral distance of (x, y) from the reverse segment's polyline.
    let reverse = &pts[cusps[0]..=cusps[1]];
    let lateral = |x: f64, y: f64| {
        reverse
            .windows(2)
            .map(|w| {
                let (a, b) = (w[0], w[1]);
                let (dx, dy) = (b.x - a.x, b.y - a.y);
                let l2 = dx * dx + dy * dy;
                let f = (((x - a.x) * dx + (y - a.y) * dy) / l2).clamp(0.0, 1.0);
                (x - a.x - f * dx).hypot(y - a.y - f * dy)
            })
            .fold(f64::INFINITY, f64::min)
    };

    let mut counted_total = 0u64;
    let mut answered = 0;
    // Phase 0: forward to cusp A; 1: reversing to B; 2: forward to the goal.
    let mut phase = 0;
    let mut moved = false;
    let mut stops = Vec::new();
    let mut lat2 = 0.0;
    let mut lat_n = 0usize;
    let mut outcome = Outcome::Running;
    // Truth at every tick, and the MPC's prediction 1 s ahead at the ticks spent reversing.
    let mut truth = Vec::new();
    let mut predicted = Vec::new();
    const AHEAD_STEPS: usize = 10;
    let ahead_ticks = (AHEAD_STEPS as f64
        * loaded.params.controller.mpc.sample_time_s
        * loaded.params.controller.rate_hz)
        .round() as usize;
    for k in 0..6000u64 {
        let n = counted(|| {
            core.step(&frame, &mut out);
        });
        if k >= 1 {
            counted_total += n;
        }
        if plant.state().v < -0.3 {
            if let Some(m) = core.mpc_output().filter(|m| m.predicted_len > AHEAD_STEPS) {
                predicted.push((truth.len(), m.predicted[AHEAD_STEPS]));
            }
        }
        if out.request_ready {
            // The planner's side, outside the counted region: the cusp path first, then
            // "keep the current path" to any later request.
            let r = &out.request;
            if answered == 0 {
                *answer = path;
                answer.status = PathStatus::NewPath;
            } else {
                *answer = PathMsg {
                    status: PathStatus::KeepCurrent,
                    ..Default::default()
                };
            }
            answer.request_id = r.request_id;
            answer.effective_tick = r.effective_tick;
            core.on_path(&answer);
            answered += 1;
        }
        outcome = plant.advance(Some(&out.actuation), &mut frame);
        let s = *plant.state();
        truth.push((s.x, s.y));
        match phase {
            0 | 2 if s.v > 0.5 => moved = true,
            1 if s.v < -0.5 => moved = true,
            _ => {}
        }
        let stopped = match phase {
            0 => moved && s.v <= 0.0,
            1 => moved && s.v >= 0.0,
            _ => false,
        };
        if stopped {
            let c = if phase == 0 { cusp_a } else { cusp_b };
            stops.push((c.x - s.x).hypot(c.y - s.y));
            phase += 1;
            moved = false;
        }
        if phase == 1 && s.v < 0.0 {
            let l = lateral(s.x, s.y);
            lat2 += l * l;
            lat_n += 1;
        }
        if outcome != Outcome::Running {
            break;
        }
    }
    let lat_rms = (lat2 / lat_n.max(1) as f64).sqrt();
    // `truth[i]` is the state after tick i's command; the prediction of tick i starts from the
    // state before it (`truth[i - 1]`), so its step 10 is `truth[i - 1 + ahead_ticks]`.
    let pred_err = predicted
        .iter()
        .filter_map(|&(i, q)| {
            let t = truth.get((i + ahead_ticks).checked_sub(1)?)?;
            Some((q.x - t.0).hypot(q.y - t.1))
        })
        .fold(0.0f64, f64::max);
    eprintln!(
        "outcome {outcome:?}, stops at the cusps {stops:.3?} m, reverse lateral RMS {lat_rms:.4} m \
         over {lat_n} ticks, prediction 1 s ahead while reversing off by at most {pred_err:.3} m \
         ({} ticks), {answered} plan requests, {counted_total} allocations",
        predicted.len()
    );
    assert_eq!(outcome, Outcome::GoalReached);
    assert_eq!(stops.len(), 2, "stops at the cusps: {stops:?}");
    for (i, d) in stops.iter().enumerate() {
        assert!(*d <= 0.3, "cusp {i}: stopped {d:.3} m from it");
    }
    assert!(lat_n > 200, "reversed for only {lat_n} ticks");
    assert!(lat_rms <= 0.2, "reverse lateral RMS {lat_rms:.3} m");
    assert!(
        predicted.len() > 200,
        "{} predictions while reversing",
        predicted.len()
    );
    assert!(
        pred_err <= 0.3,
        "the prediction 1 s ahead was {pred_err:.3} m off while reversing"
    );
    assert_eq!(
        counted_total, 0,
        "the controller tick allocated {counted_total} times"
    );
}
