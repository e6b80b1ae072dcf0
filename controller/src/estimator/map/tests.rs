//! Unit tests of the map generator: confirmation, versions, overflow, hand-overs to and from
//! the tracker, urgent confirmation.

use super::*;

fn det(t: f64, x: f64, y: f64, r: f64) -> GlobalDetection {
    GlobalDetection {
        t_s: t,
        x,
        y,
        cov: Matrix2::new(0.04, 0.0, 0.0, 0.04),
        cov_sensor: Matrix2::new(0.04, 0.0, 0.0, 0.04),
        radius: r,
        range_rate: 0.0,
        range_rate_var: 0.01,
        range_rate_residual: 0.0,
        moving: false,
        radar_x: 0.0,
        radar_y: 0.0,
        radar_vx: 0.0,
        radar_vy: 0.0,
    }
}

fn builder() -> MapBuilder {
    let d = crate::estimator::tests_support::defaults();
    let e = &d.controller.estimator;
    MapBuilder::new(
        &e.map,
        e.tracker.confirm_hits,
        e.tracker.moving_speed_min_mps,
    )
    .unwrap()
}

fn scan(m: &mut MapBuilder, g: &GlobalDetection) -> usize {
    let mut buf = [CandidateFit::default(); 4];
    match m.gate(g) {
        Some((i, _)) => m.absorb(i, g),
        None => m.add_to_candidates(g),
    }
    m.end_scan(g.t_s, &mut buf)
}

/// [`scan`] with the motion fit fed (the tracker frame equal to the global one): the
/// number handed to the tracker.
fn scan_with_motion(m: &mut MapBuilder, g: &GlobalDetection) -> usize {
    let mut buf = [CandidateFit::default(); 4];
    match m.gate(g) {
        Some((i, _)) => m.absorb_with(i, g, g),
        None => m.add_to_candidates(g),
    }
    m.end_scan(g.t_s, &mut buf)
}

/// Deterministic ±`a` jitter, different per scan and axis.
fn jitter(k: usize, a: f64) -> (f64, f64) {
    let u = ((k * 7919) % 1000) as f64 / 1000.0 - 0.5;
    let w = ((k * 104_729) % 1000) as f64 / 1000.0 - 0.5;
    (2.0 * a * u, 2.0 * a * w)
}

#[test]
fn a_mapped_obstacle_that_walks_away_goes_to_the_tracker_and_a_static_one_stays() {
    // Static for 3 s (mapped), then walking at 0.3 m/s across: out of the map and handed
    // to the tracker within a few seconds (a walking-pace crosser's range rate is that of
    // a static object, so only the position fit can tell).
    let mut m = builder();
    let mut snap = MapSnapshot::default();
    let mut handed_at = None;
    for k in 0..300 {
        let t = k as f64 * 0.05;
        let y = 5.0 + if t > 3.0 { 0.3 * (t - 3.0) } else { 0.0 };
        let (jx, jy) = jitter(k, 0.1);
        let n = scan_with_motion(&mut m, &det(t, 10.0 + jx, y + jy, 1.0));
        if t < 3.0 {
            m.snapshot(&mut snap);
            assert_eq!(n, 0, "handed while standing, t {t}");
        }
        if n > 0 && handed_at.is_none() {
            handed_at = Some(t);
        }
    }
    let t = handed_at.expect("never handed to the tracker");
    assert!(t < 3.0 + 4.0, "handed at {t} s");
    assert!(m.counters().unmapped_moving >= 1);
    // Standing still for 15 s with the same jitter: mapped, never handed.
    let mut m = builder();
    for k in 0..300 {
        let t = k as f64 * 0.05;
        let (jx, jy) = jitter(k, 0.1);
        assert_eq!(
            scan_with_motion(&mut m, &det(t, 10.0 + jx, 5.0 + jy, 1.0)),
            0
        );
    }
    m.snapshot(&mut snap);
    assert_eq!(snap.count, 1);
    assert_eq!(m.counters().unmapped_moving, 0);
}

#[test]
fn confirmation_once_and_version_only_on_content_change() {
    let mut m = builder();
    let mut snap = MapSnapshot::default();
    let mut versions = 0;
    let mut last_v = 0;
    for k in 0..200 {
        let t = k as f64 * 0.05;
        // Alternating ±0.05 m jitter: refinement must not bump the version.
        let j = if k % 2 == 0 { 0.05 } else { -0.05 };
        scan(&mut m, &det(t, 10.0 + j, 5.0 - j, 1.0));
        m.snapshot(&mut snap);
        if snap.version != last_v {
            versions += 1;
            last_v = snap.version;
        }
    }
    assert_eq!(snap.count, 1);
    assert_eq!(versions, 1);
    let o = snap.obstacles()[0];
    assert!((o.x - 10.0).abs() < 0.1 && (o.y - 5.0).abs() < 0.1 && (o.radius - 1.0).abs() < 1e-9);
    // Confirmation needed confirm_hits detections spread over confirm_min_age_s.
    let age = crate::estimator::tests_support::defaults()
        .controller
        .estimator
        .map
        .confirm_min_age_s;
    let scans_to_confirm = (age / 0.05).ceil() as u32 + 1;
    assert!(m.counters().associated >= 200 - scans_to_confirm);
    // A real shift of 1 m in the detections bumps the version once the average follows.
    for k in 200..1200 {
        scan(&mut m, &det(k as f64 * 0.05, 11.0, 5.0, 1.0));
    }
    m.snapshot(&mut snap);
    assert!(snap.version > 1);
    assert_eq!(snap.count, 1);
}

#[test]
fn urgent_confirmation_only_close_ahead_at_speed_and_static() {
    let urgent = crate::estimator::tests_support::defaults()
        .controller
        .estimator
        .map
        .urgent_confirm_hits;
    // Scans until the candidate at `x` enters, with the ego at the origin at `speed`;
    // `moving` marks every detection's range rate as a mover's.
    let scans_to_enter = |x: f64, speed: f64, moving: bool| {
        let mut m = builder();
        for k in 0..200u32 {
            let mut g = det(k as f64 * 0.05, x, 0.0, 1.0);
            g.moving = moving;
            m.set_ego(0.0, 0.0, speed);
            scan(&mut m, &g);
            if !m.is_empty() {
                return Some(k + 1);
            }
        }
        None
    };
    // 10 m ahead at 15 m/s (reached in 0.7 s): after the urgent hit count.
    assert_eq!(scans_to_enter(10.0, 15.0, false), Some(urgent));
    // The same obstacle with the truck standing, or 60 m ahead: the usual confirmation.
    let usual = scans_to_enter(10.0, 0.0, false).unwrap();
    assert!(usual > 3 * urgent, "{usual}");
    assert_eq!(scans_to_enter(60.0, 15.0, false), Some(usual));
    // Range rates that say it moves: never entered early (it goes to the tracker).
    assert_eq!(scans_to_enter(10.0, 15.0, true), None);
}

#[test]
fn standing_track_enters_once() {
    let mut m = builder();
    let cov = Matrix2::identity() * 0.01;
    m.enter_standing(30.0, 5.0, &cov, 1.0, 60);
    assert_eq!((m.len(), m.version()), (1, 1));
    // Again (the same object, re-acquired and handed back): merged, no duplicate.
    m.enter_standing(30.05, 5.0, &cov, 1.0, 60);
    assert_eq!((m.len(), m.version()), (1, 1));
    // Its detections now associate with the entry.
    assert!(m.gate(&det(10.0, 30.0, 5.0, 1.0)).is_some());
    // Non-finite input is ignored.
    m.enter_standing(f64::NAN, 5.0, &cov, 1.0, 60);
    assert_eq!(m.len(), 1);
    assert_eq!(m.counters().from_tracker, 2);
}

#[test]
fn single_clutter_never_enters() {
    let mut m = builder();
    for k in 0..100 {
        let t = k as f64 * 0.05;
        scan(&mut m, &det(t, 5.0 + 7.0 * k as f64, -3.0 * k as f64, 0.5));
    }
    assert!(m.is_empty());
    assert_eq!(m.version(), 0);
    assert!(m.counters().candidates_expired > 0);
}

#[test]
fn moving_candidate_goes_to_tracker() {
    let mut m = builder();
    let mut handed = 0;
    let mut fit = CandidateFit::default();
    for k in 0..40 {
        let t = k as f64 * 0.05;
        let mut buf = [CandidateFit::default(); 4];
        let g = det(t, 20.0 + 3.0 * t, 4.0 * t, 1.0);
        match m.gate(&g) {
            Some((i, _)) => m.absorb(i, &g),
            None => m.add_to_candidates(&g),
        }
        let n = m.end_scan(t, &mut buf);
        if n > 0 {
            fit = buf[0];
            handed += n;
            // From here on the tracker would take the detections.
            break;
        }
    }
    assert!(m.is_empty());
    assert_eq!(handed, 1);
    assert!(
        (fit.vx - 3.0).abs() < 1e-6 && (fit.vy - 4.0).abs() < 1e-6,
        "{fit:?}"
    );
}

#[test]
fn full_map_counts_overflow_once_per_obstacle() {
    let mut m = builder();
    let mut buf = [CandidateFit::default(); 4];
    let n = MAX_MAP_OBSTACLES + 6;
    let mut t = 0.0;
    // Batches of 20 (the candidate list holds 32), each seen long enough to be confirmed.
    let age = crate::estimator::tests_support::defaults()
        .controller
        .estimator
        .map
        .confirm_min_age_s;
    let reps = ((age / 0.05).ceil() as usize + 2).max(12);
    for batch in (0..n).collect::<Vec<_>>().chunks(20) {
        for _ in 0..reps {
            for &i in batch {
                let g = det(t, 10.0 * (i % 10) as f64, 10.0 * (i / 10) as f64, 1.0);
                match m.gate(&g) {
                    Some((k, _)) => m.absorb(k, &g),
                    None => m.add_to_candidates(&g),
                }
            }
            m.end_scan(t, &mut buf);
            t += 0.05;
        }
    }
    let mut snap = MapSnapshot::default();
    m.snapshot(&mut snap);
    assert_eq!(snap.count as usize, MAX_MAP_OBSTACLES);
    assert_eq!(snap.overflow, 6);
    // More detections of the overflowed ones do not count them again.
    for _ in 0..12 {
        for i in MAX_MAP_OBSTACLES..n {
            let g = det(t, 10.0 * (i % 10) as f64, 10.0 * (i / 10) as f64, 1.0);
            match m.gate(&g) {
                Some((k, _)) => m.absorb(k, &g),
                None => m.add_to_candidates(&g),
            }
        }
        m.end_scan(t, &mut buf);
        t += 0.05;
    }
    m.snapshot(&mut snap);
    assert_eq!(snap.overflow, 6);
    // Every mapped centre is distinct (no duplicates).
    let o = snap.obstacles();
    for a in 0..o.len() {
        for b in a + 1..o.len() {
            assert!((o[a].x - o[b].x).hypot(o[a].y - o[b].y) > 5.0);
        }
    }
}

#[test]
fn a_mover_close_to_the_driving_truck_goes_to_the_tracker_early() {
    let d = crate::estimator::tests_support::defaults();
    let urgent = d.controller.estimator.map.urgent_track_hits;
    let usual = d.controller.estimator.tracker.confirm_hits;
    assert!(urgent < usual);
    // Scans until a candidate at `x` whose range rates say it moves goes to the tracker, with
    // the ego at the origin at `speed`, and whether it went as urgent.
    let hand_over = |x: f64, speed: f64| {
        let mut m = builder();
        let mut buf = [CandidateFit::default(); 4];
        for k in 0..200u32 {
            let mut g = det(k as f64 * 0.05, x, 0.0, 1.0);
            g.moving = true;
            m.set_ego(0.0, 0.0, speed);
            match m.gate(&g) {
                Some((i, _)) => m.absorb(i, &g),
                None => m.add_to_candidates(&g),
            }
            if m.end_scan(g.t_s, &mut buf) > 0 {
                return Some((k + 1, buf[0].urgent));
            }
        }
        None
    };
    // 7 m beside a truck at 6 m/s (inside 2 s of travel): early, and marked urgent.
    assert_eq!(hand_over(7.0, 6.0), Some((urgent, true)));
    // The truck standing, or the mover 40 m away: the usual hit count.
    assert_eq!(hand_over(7.0, 0.0), Some((usual, false)));
    assert_eq!(hand_over(40.0, 6.0), Some((usual, false)));
}
