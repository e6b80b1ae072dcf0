//! Unit tests of the low-level MPC (module [`super`]): the tick's iteration budget, static
//! obstacles far from the plan, the steering-rate rows, the tracking Hessian summed in blocks.

use super::*;
use ipc_types::{MapObstacle, MotionModel, PathPoint, Track, MAX_PATH_POINTS};

fn mpc(method: &str) -> LowLevelMpc {
    let text = format!(
        "name = \"t\"\nseed = 1\nduration_s = 60.0\n[map]\nx_min = -50.0\nx_max = 250.0\n\
         y_min = -100.0\ny_max = 100.0\n[start]\nx = 0.0\ny = 0.0\nheading = 0.0\n\
         [goal]\nx = 150.0\ny = 0.0\nheading = 0.0\n[controller]\nkind = \"mpc\"\n\
         moving_obstacle_method = {method}\n"
    );
    let loaded = config::load_scenario_str(&text, "t.toml").expect("scenario");
    LowLevelMpc::new(&loaded.params).expect("mpc")
}

/// A straight path along `y` at 6 m/s, points every 0.5 m.
fn lane(y: f64) -> PathMsg {
    let mut p = PathMsg {
        request_id: 1,
        status: PathStatus::NewPath,
        ..Default::default()
    };
    let n = 400.min(MAX_PATH_POINTS);
    for i in 0..n {
        p.points[i] = PathPoint {
            t: i as f64 * 0.5 / 6.0,
            x: i as f64 * 0.5,
            y,
            heading: 0.0,
            speed: 6.0,
            curvature: 0.0,
        };
    }
    p.count = n as u32;
    p
}

fn track(x: f64, y: f64, heading: f64, speed: f64) -> TrackList {
    let mut t = TrackList::default();
    t.tracks[0] = Track {
        x,
        y,
        heading,
        speed,
        radius: 1.0,
        id: 7,
        model: MotionModel::ConstantVelocity,
        ..Default::default()
    };
    t.count = 1;
    t
}

fn input<'a>(
    x: f64,
    y: f64,
    v: f64,
    path: &'a PathMsg,
    map: &'a MapSnapshot,
    tracks: &'a TrackList,
    tick: u64,
) -> MpcInput<'a> {
    let mut estimate = EgoEstimate::default();
    estimate.pose.x = x;
    estimate.pose.y = y;
    estimate.pose.speed = v;
    MpcInput {
        estimate,
        path,
        map,
        tracks,
        tick,
        time_s: tick as f64 * 0.02,
    }
}

/// A map holding one obstacle of radius 1 m at `(x, y)`.
fn one_obstacle(x: f64, y: f64) -> MapSnapshot {
    let mut map = MapSnapshot::default();
    map.obstacles[0] = MapObstacle {
        x,
        y,
        radius: 1.0,
        ..Default::default()
    };
    map.count = 1;
    map
}

#[test]
fn all_solves_of_a_tick_share_the_iteration_budget() {
    // With `auto` a new conflict costs an extra candidate solve; with a tight budget the
    // two solves together never use more than it.
    let mut m = mpc("\"auto\"");
    let budget = 12;
    m.set_max_iterations(budget);
    let path = lane(0.0);
    let map = MapSnapshot::default();
    let mut out = MpcOutput::default();
    let mut two = 0;
    for tick in 0..40u64 {
        let t = tick as f64 * 0.02;
        // Crossing from the left 20 m ahead, into the truck's way.
        let tracks = track(20.0, 8.0 - 2.0 * t, -std::f64::consts::FRAC_PI_2, 2.0);
        m.step(
            &input(6.0 * t, 0.0, 6.0, &path, &map, &tracks, tick),
            &mut out,
        );
        assert!(
            out.iterations <= budget as u32,
            "tick {tick}: {}",
            out.iterations
        );
        if out.solves == 2 {
            two += 1;
        }
    }
    assert!(two > 0, "no tick evaluated a candidate method");
}

#[test]
fn selected_obstacles_far_from_the_plan_add_no_variable_and_change_nothing() {
    // One obstacle beside the lane, within activation_m of the plan, and six within
    // obstacle_range_m of the truck but 25 m to the side: the six are selected, get no
    // row and (now) no slack, and the commands are those of the map without them.
    let near = one_obstacle(25.0, 3.5);
    let mut crowded = near;
    for i in 0..6 {
        crowded.obstacles[1 + i] = MapObstacle {
            x: 20.0 + 8.0 * i as f64,
            y: if i % 2 == 0 { 25.0 } else { -25.0 },
            radius: 1.0,
            ..Default::default()
        };
    }
    crowded.count = 7;
    let path = lane(0.0);
    let tracks = TrackList::default();
    let (mut a, mut b) = (mpc("\"auto\""), mpc("\"auto\""));
    let (mut oa, mut ob) = (MpcOutput::default(), MpcOutput::default());
    for tick in 0..50u64 {
        let x = 6.0 * tick as f64 * 0.02;
        a.step(&input(x, 0.0, 6.0, &path, &near, &tracks, tick), &mut oa);
        b.step(&input(x, 0.0, 6.0, &path, &crowded, &tracks, tick), &mut ob);
        assert_eq!(oa.status, MpcStatus::Solved, "tick {tick}");
        assert_eq!(b.static_sel.len(), 7, "tick {tick}: all seven are selected");
        // State-limit slack, the near obstacle's slack, 8 blocks of 3 inputs.
        assert_eq!((oa.qp_vars, ob.qp_vars), (26, 26), "tick {tick}");
        assert_eq!(oa.qp_rows, ob.qp_rows, "tick {tick}");
        assert_eq!(oa.actuation, ob.actuation, "tick {tick}");
    }
}

#[test]
fn steering_rate_holds_at_every_step_with_rows_only_at_block_starts() {
    // A 3.5 m lane change at 6 m/s asks for the steering rate's limit. The QP has the
    // steering-rate rows only at the first step of each block; the solution must keep
    // |c_d − c_k| ≤ T_steer ċ_max (+ the state slack) at every step all the same.
    let mut m = mpc("\"auto\"");
    let path = lane(3.5);
    let (map, tracks) = (MapSnapshot::default(), TrackList::default());
    let mut out = MpcOutput::default();
    let mdl = m.model;
    let cap = mdl.t_steer * mdl.max_curvature_rate;
    let mut tightest: f64 = 0.0;
    let mut est_c = 0.0;
    for tick in 0..100u64 {
        let mut inp = input(
            6.0 * tick as f64 * 0.02,
            0.0,
            6.0,
            &path,
            &map,
            &tracks,
            tick,
        );
        inp.estimate.curvature = est_c;
        m.step(&inp, &mut out);
        assert_eq!(out.status, MpcStatus::Solved, "tick {tick}");
        let s0 = m.sol[0];
        let mut c = est_c.clamp(-mdl.max_curvature, mdl.max_curvature);
        let r = m.h / mdl.t_steer;
        for k in 1..=m.n {
            let cd = m.sol_input(m.block_of[k - 1])[iu::CD];
            c = (c + r * cd) / (1.0 + r);
            let used = (cd - c).abs() / cap;
            assert!(used <= 1.0 + s0 + 1e-7, "tick {tick} step {k}: {used}");
            tightest = tightest.max(used);
        }
        // The truck follows its own curvature demand with the steering lag.
        let cd0 = out.actuation.curvature_demand_1pm;
        est_c += (cd0 - est_c) * (0.02 / mdl.t_steer);
    }
    assert!(
        tightest > 0.9,
        "the lane change never came near the limit: {tightest}"
    );
}

#[test]
fn tracking_hessian_in_register_blocks_matches_the_per_step_updates_bit_for_bit() {
    // The tracking cost's H and g summed in blocks over the steps (`build_tracking_cost`)
    // against the plain form: each step's four rank-one terms added to H and g in memory, the
    // steps in order. Same operations in the same order per element, so equal to the bit.
    let mut m = mpc("\"auto\"");
    let path = lane(2.0);
    let map = one_obstacle(30.0, 1.0);
    let mut out = MpcOutput::default();
    for tick in 0..60u64 {
        let t = tick as f64 * 0.02;
        let tracks = track(25.0, 8.0 - 2.0 * t, -std::f64::consts::FRAC_PI_2, 2.0);
        let inp = input(6.0 * t, 0.0, 6.0, &path, &map, &tracks, tick);
        m.step(&inp, &mut out);
        if tick % 10 != 9 {
            continue;
        }
        assert!(m.build_only(&inp));
        let ns = m.ns();
        let nz = ns + 3 * m.nb;
        assert!(ns > 1, "tick {tick}: the obstacle has a slack");
        let x0 = m.cvec[0];
        let w = m.tracking_weights();
        m.qp.reset(nz);
        m.build_dynamics(&x0);
        m.build_tracking_cost(&w);
        // The plain form.
        let mut h = vec![0.0f64; nz * nz];
        let mut g = vec![0.0f64; nz];
        for k in 1..=m.n {
            let wf = if k == m.n { m.p.terminal_factor } else { 1.0 };
            let r = m.refs[k];
            let hi = ns + 3 * (m.block_of[k - 1] + 1);
            let (sr, cr) = m.refs_sc[k];
            let terms = [
                ([-sr, cr, 0.0, 0.0], -sr * r.x + cr * r.y, w.lateral),
                ([cr, sr, 0.0, 0.0], cr * r.x + sr * r.y, m.p.w_longitudinal),
                ([0.0, 0.0, 0.0, 1.0], r.heading, w.heading),
                ([0.0, 0.0, 1.0, 0.0], r.speed, m.p.w_speed),
            ];
            let mut q = [[0.0f64; 64]; 4];
            let mut wt = [0.0f64; 4];
            let mut e0 = [0.0f64; 4];
            for (t, (a, target, wgt)) in terms.iter().enumerate() {
                let wgt = wgt * wf;
                if wgt <= 0.0 {
                    continue;
                }
                wt[t] = wgt;
                let c = m.cvec[k];
                e0[t] = a[0] * c[ix::X] + a[1] * c[ix::Y] + a[2] * c[ix::V] + a[3] * c[ix::PSI]
                    - target;
                let row = |st: usize, j: usize| m.gmat[(k * NX + st) * nz + j];
                for j in ns..hi {
                    q[t][j] = match t {
                        0 | 1 => {
                            let mut v = 0.0;
                            for (st, cf) in [(ix::X, a[0]), (ix::Y, a[1])] {
                                if cf != 0.0 {
                                    v += cf * row(st, j);
                                }
                            }
                            v
                        }
                        2 => row(ix::PSI, j),
                        _ => row(ix::V, j),
                    };
                }
            }
            for i in ns..hi {
                let w2: [f64; 4] = core::array::from_fn(|t| 2.0 * wt[t] * q[t][i]);
                g[i] = g[i] + w2[0] * e0[0] + w2[1] * e0[1] + w2[2] * e0[2] + w2[3] * e0[3];
                for j in i..hi {
                    h[i * nz + j] = h[i * nz + j]
                        + w2[0] * q[0][j]
                        + w2[1] * q[1][j]
                        + w2[2] * q[2][j]
                        + w2[3] * q[3][j];
                }
            }
        }
        for i in ns..nz {
            for j in ns..i {
                h[i * nz + j] = h[j * nz + i];
            }
        }
        for i in 0..nz {
            assert_eq!(
                m.qp.g[i].to_bits(),
                g[i].to_bits(),
                "tick {tick}: g[{i}] {} against {}",
                m.qp.g[i],
                g[i]
            );
            for j in 0..nz {
                assert_eq!(
                    m.qp.h_at(i, j).to_bits(),
                    h[i * nz + j].to_bits(),
                    "tick {tick}: H[{i}][{j}] {} against {}",
                    m.qp.h_at(i, j),
                    h[i * nz + j]
                );
            }
        }
    }
}

#[test]
fn condensing_in_one_pass_matches_the_column_solves_bit_for_bit_as_the_widths_change() {
    // `build_dynamics` solves G_k's columns straight into G_{k+1}'s rows and leaves the zero
    // columns (slacks, later blocks) as they are while the widths stay: against the plain
    // form, each column of G_k plus h ∂f/∂u on step k's block, solved by `EulerFactors::solve`,
    // every other column zero. A track that comes and goes changes the slack count (the
    // width) between ticks, so the zero columns must follow.
    let mut m = mpc("\"auto\"");
    let path = lane(2.0);
    let map = one_obstacle(30.0, 1.0);
    let mut out = MpcOutput::default();
    let mut widths = std::collections::BTreeSet::new();
    for tick in 0..60u64 {
        let t = tick as f64 * 0.02;
        let tracks = if (20..40).contains(&tick) {
            TrackList::default()
        } else {
            track(25.0, 8.0 - 2.0 * t, -std::f64::consts::FRAC_PI_2, 2.0)
        };
        let inp = input(6.0 * t, 0.0, 6.0, &path, &map, &tracks, tick);
        m.step(&inp, &mut out);
        if !m.build_only(&inp) {
            continue;
        }
        let ns = m.ns();
        let nz = ns + 3 * m.nb;
        widths.insert(nz);
        let g = |k: usize, st: usize, j: usize| m.gmat[(k * NX + st) * nz + j];
        for j in 0..nz {
            for st in 0..NX {
                assert_eq!(g(0, st, j).to_bits(), 0, "tick {tick}: G_0");
            }
        }
        for k in 0..m.n {
            let ef = m.euler[k];
            let base = ns + 3 * m.block_of[k];
            let hi = base + 3;
            for j in 0..nz {
                let expect = if (ns..hi).contains(&j) {
                    let mut r: [f64; NX] = core::array::from_fn(|st| g(k, st, j));
                    if j >= base {
                        ef.add_input(&mut r, j - base);
                    }
                    ef.solve(&r)
                } else {
                    [0.0; NX]
                };
                for st in 0..NX {
                    assert_eq!(
                        g(k + 1, st, j).to_bits(),
                        expect[st].to_bits(),
                        "tick {tick}, step {k}, state {st}, column {j} of {nz}"
                    );
                }
            }
        }
    }
    assert!(widths.len() > 1, "the width never changed: {widths:?}");
}
