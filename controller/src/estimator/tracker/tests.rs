//! Unit tests of the tracker: closed-form predictions, capacity, standing tracks.

use super::*;
use crate::estimator::map::CandidateFit;
use crate::estimator::radar::GlobalDetection;

#[test]
fn closed_form_predictions() {
    let cv = Track {
        x: 1.0,
        y: 2.0,
        heading: 0.5,
        speed: 3.0,
        model: MotionModel::ConstantVelocity,
        ..Default::default()
    };
    let (x, y) = predict_track(&cv, 2.0);
    assert!((x - (1.0 + 6.0 * 0.5f64.cos())).abs() < 1e-12);
    assert!((y - (2.0 + 6.0 * 0.5f64.sin())).abs() < 1e-12);
    // Full circle returns to the start.
    let ct = Track {
        turn_rate: 0.25,
        model: MotionModel::CoordinatedTurn,
        ..cv
    };
    let (x, y) = predict_track(&ct, 2.0 * core::f64::consts::PI / 0.25);
    assert!((x - 1.0).abs() < 1e-9 && (y - 2.0).abs() < 1e-9);
    // Quarter circle: radius v/ω = 12 m.
    let ct0 = Track { heading: 0.0, ..ct };
    let (x, y) = predict_track(&ct0, core::f64::consts::FRAC_PI_2 / 0.25);
    assert!((x - 13.0).abs() < 1e-9 && (y - 14.0).abs() < 1e-9);
    let mut buf = [(0.0, 0.0); 5];
    predict_horizon(&cv, 0.0, 0.5, &mut buf);
    assert_eq!(buf[0], (1.0, 2.0));
    assert_eq!(buf[4], predict_track(&cv, 2.0));
}

#[test]
fn a_standing_track_goes_back_to_the_map_a_moving_one_does_not() {
    let d = crate::estimator::tests_support::defaults();
    let e = &d.controller.estimator;
    let mut tr = Tracker::new(&e.tracker).unwrap();
    let det = |t: f64, x: f64, y: f64, vx: f64, vy: f64| GlobalDetection {
        t_s: t,
        x,
        y,
        cov: Matrix2::identity() * 0.04,
        cov_sensor: Matrix2::identity() * 0.04,
        radius: 1.0,
        range_rate: (x * vx + y * vy) / x.hypot(y),
        range_rate_var: 0.01,
        range_rate_residual: 0.0,
        moving: false,
        radar_x: 0.0,
        radar_y: 0.0,
        radar_vx: 0.0,
        radar_vy: 0.0,
    };
    // As the map hands them over: a static object with a spurious 0.6 m/s fit, and a mover.
    for (x, y, vx) in [(30.0, 5.0, 0.6), (40.0, -5.0, 2.0)] {
        tr.spawn(&CandidateFit {
            t_s: 0.0,
            x,
            y,
            vx,
            vy: 0.0,
            pos_var: 0.05,
            vel_var: 0.1,
            radius: 1.0,
            n: 16,
            ..Default::default()
        });
    }
    let min_age = e.tracker.standing_to_map_s;
    let mut taken = None;
    for k in 1..200 {
        let t = k as f64 * 0.05;
        tr.begin_scan(t);
        for g in [
            det(t, 30.0, 5.0, 0.0, 0.0),
            det(t, 40.0 + 2.0 * t, -5.0, 2.0, 0.0),
        ] {
            if let Some((i, _)) = tr.gate(&g) {
                tr.update(i, &g);
            }
        }
        if let Some(st) = tr.take_standing(t, min_age, e.map.static_speed_max_mps) {
            assert!(taken.is_none(), "taken twice");
            taken = Some((t, st));
        }
    }
    let (t, st) = taken.expect("the standing track went back to the map");
    assert!(t >= min_age, "taken at {t} s");
    assert!(
        (st.x - 30.0).abs() < 0.1 && (st.y - 5.0).abs() < 0.1,
        "{st:?}"
    );
    assert!((st.radius - 1.0).abs() < 1e-9 && st.updates > 50);
    assert_eq!(tr.len(), 1, "the mover stays a track");
    assert_eq!(tr.counters().to_map, 1);
}

#[test]
fn capacity_is_fixed_and_overflow_counted() {
    let d = crate::estimator::tests_support::defaults();
    let mut tr = Tracker::new(&d.controller.estimator.tracker).unwrap();
    for i in 0..(MAX_TRACKS + 4) {
        tr.spawn(&CandidateFit {
            t_s: 0.0,
            x: 20.0 * i as f64,
            y: 0.0,
            vx: 2.0,
            vy: 0.0,
            pos_var: 0.05,
            vel_var: 0.1,
            radius: 1.0,
            n: 16,
            ..Default::default()
        });
    }
    assert_eq!(tr.len(), MAX_TRACKS);
    assert_eq!(tr.counters().overflow, 4);
    let mut out = TrackList::default();
    tr.snapshot(0.0, &mut out);
    assert_eq!(out.count, 0, "tentative tracks are not published");
    assert_eq!(out.overflow, 4);
}

#[test]
fn an_urgent_hand_over_is_published_at_once() {
    let d = crate::estimator::tests_support::defaults();
    let mut out = TrackList::default();
    for urgent in [false, true] {
        let mut tr = Tracker::new(&d.controller.estimator.tracker).unwrap();
        tr.spawn(&CandidateFit {
            t_s: 0.0,
            x: 7.0,
            y: 3.0,
            vx: 0.0,
            vy: -2.5,
            pos_var: 0.05,
            vel_var: 0.3,
            radius: 1.5,
            n: 6,
            urgent,
            ..Default::default()
        });
        tr.snapshot(0.0, &mut out);
        assert_eq!(out.count, u32::from(urgent), "urgent {urgent}");
    }
}
