//! Overlapping and nested obstacles (issue 15): the radar reports each object of the field
//! in every scan (an object list, one detection per object, ordered nearest first), so two
//! circles that overlap give two detections per scan with their own centres and radii. The
//! map must keep what the radar saw covered: the union of the mapped circles contains every
//! true circle (up to the radar's noise), and no merge shrinks a mapped circle.

use super::*;

/// Noise of the simulated detections: centre σ per axis, radius σ [m].
const CENTRE_STD_M: f64 = 0.1;
const RADIUS_STD_M: f64 = 0.1;
/// Coverage tolerance: a little more than the noise of an averaged centre and radius.
const COVER_TOL_M: f64 = 0.15;

/// Deterministic Gaussian noise (splitmix64 + Box-Muller).
struct Noise(u64);
impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn normal(&mut self, std: f64) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        std * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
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

fn det(t: f64, x: f64, y: f64, r: f64) -> GlobalDetection {
    let v = CENTRE_STD_M * CENTRE_STD_M;
    GlobalDetection {
        t_s: t,
        x,
        y,
        cov: Matrix2::new(v, 0.0, 0.0, v),
        cov_sensor: Matrix2::new(v, 0.0, 0.0, v),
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

/// One radar scan of `truth` (x, y, r) from a radar at the origin, as the estimator feeds
/// the map: every object once, nearest point first, each detection associated with a mapped
/// obstacle or given to the candidates, then the end of the scan.
fn scan(m: &mut MapBuilder, t: f64, truth: &[(f64, f64, f64)], noise: &mut Noise) {
    let mut dets = [None; 8];
    for (slot, &(x, y, r)) in dets.iter_mut().zip(truth) {
        *slot = Some(det(
            t,
            x + noise.normal(CENTRE_STD_M),
            y + noise.normal(CENTRE_STD_M),
            r + noise.normal(RADIUS_STD_M),
        ));
    }
    let n = truth.len();
    dets[..n].sort_by(|a, b| {
        let range = |g: &Option<GlobalDetection>| {
            let g = g.unwrap();
            g.x.hypot(g.y) - g.radius
        };
        range(a).total_cmp(&range(b))
    });
    let mut choice = [None; 8];
    m.associate(&dets[..n], &mut choice[..n]);
    for (g, c) in dets[..n].iter().zip(choice) {
        let g = g.as_ref().unwrap();
        match c {
            Some((i, _)) => m.absorb(i, g),
            None => m.add_to_candidates(g),
        }
    }
    let mut buf = [CandidateFit::default(); 4];
    m.end_scan(t, &mut buf);
}

/// Largest distance by which a sample point of a true circle (its centre and rings at
/// half and full radius) lies outside every mapped circle.
fn uncovered(mapped: &[MapObstacle], truth: &[(f64, f64, f64)]) -> f64 {
    let mut worst: f64 = f64::NEG_INFINITY;
    for &(x, y, r) in truth {
        for ring in [0.0, 0.5, 1.0] {
            for k in 0..36 {
                let a = k as f64 * std::f64::consts::TAU / 36.0;
                let (px, py) = (x + ring * r * a.cos(), y + ring * r * a.sin());
                let out = mapped
                    .iter()
                    .map(|o| (px - o.x).hypot(py - o.y) - o.radius)
                    .fold(f64::INFINITY, f64::min);
                worst = worst.max(out);
            }
        }
    }
    worst
}

/// How far the circle `(x, y, r)` sticks out of the circle `o`: ≤ 0 when it is inside.
fn outside(x: f64, y: f64, r: f64, o: (f64, f64, f64)) -> f64 {
    (x - o.0).hypot(y - o.1) + r - o.2
}

/// Scans `truth` for `duration_s` at 20 Hz. After every scan that merged a candidate, each
/// mapped circle (refined and published) must contain its circle from before the scan,
/// up to the refinement of one scan. Returns the final snapshot.
fn run(truth: &[(f64, f64, f64)], duration_s: f64, seed: u64) -> (MapBuilder, MapSnapshot) {
    let mut m = builder();
    let mut noise = Noise(seed);
    let mut snap = MapSnapshot::default();
    let mut before = MapSnapshot::default();
    let mut refined_before = [(0.0, 0.0, 0.0); MAX_MAP_OBSTACLES];
    let scans = (duration_s / 0.05) as u32;
    for k in 0..scans {
        let t = k as f64 * 0.05;
        let merged = m.counters().merged;
        m.snapshot(&mut before);
        for (i, slot) in refined_before.iter_mut().enumerate().take(m.len()) {
            *slot = m.refined(i).unwrap();
        }
        let n_before = m.len();
        scan(&mut m, t, truth, &mut noise);
        m.snapshot(&mut snap);
        if m.counters().merged == merged {
            continue;
        }
        for (i, &(x, y, r)) in refined_before.iter().enumerate().take(n_before) {
            let now = m.refined(i).unwrap();
            let out = outside(x, y, r, now);
            assert!(
                out <= 0.05,
                "scan {k}: merge shrank refined obstacle {i} from {:?} to {now:?}",
                (x, y, r)
            );
        }
        for o in before.obstacles() {
            let now = snap.obstacles().iter().find(|p| p.id == o.id).unwrap();
            let out = outside(o.x, o.y, o.radius, (now.x, now.y, now.radius));
            assert!(
                out <= 0.05,
                "scan {k}: merge shrank published obstacle {o:?} to {now:?}"
            );
        }
    }
    (m, snap)
}

fn assert_covered(truth: &[(f64, f64, f64)], seed: u64) {
    let (m, snap) = run(truth, 10.0, seed);
    let mapped = snap.obstacles();
    let worst = uncovered(mapped, truth);
    assert!(
        worst <= COVER_TOL_M,
        "seed {seed}: a true circle sticks {worst:.2} m out of the map\n truth {truth:?}\n \
         map {mapped:?}\n counters {:?}",
        m.counters()
    );
    // Each true circle has its own entry (the map is faithful: a nested circle is not
    // folded into its neighbour), and none twice.
    assert_eq!(mapped.len(), truth.len(), "seed {seed}: map {mapped:?}");
    for &(x, y, _) in truth {
        let near = mapped
            .iter()
            .filter(|o| (o.x - x).hypot(o.y - y) < 0.5)
            .count();
        assert_eq!(near, 1, "seed {seed}: ({x}, {y}) in map {mapped:?}");
    }
}

#[test]
fn small_circle_nested_inside_a_big_one_stays_covered() {
    for seed in 1..=5 {
        // Fully inside: centre 2.2 m from the big one's, 1.5 m radius (reaches 3.7 of 6).
        assert_covered(&[(40.0, 0.0, 6.0), (42.0, -1.0, 1.5)], seed);
    }
}

#[test]
fn small_circle_across_the_edge_of_a_big_one_stays_covered() {
    for seed in 1..=5 {
        // Across the edge: 4.2 m from the big centre, radius 3 (1.2 m outside the 6 m one).
        assert_covered(&[(40.0, 0.0, 6.0), (40.0, -4.2, 3.0)], seed);
    }
}

#[test]
fn two_circles_overlapping_across_each_other_stay_covered() {
    for seed in 1..=5 {
        // Similar radii (within the radius gate), centres 2.6 m apart.
        assert_covered(&[(40.0, 0.0, 3.0), (41.5, -2.1, 2.5)], seed);
    }
}

#[test]
fn a_duplicate_of_the_same_object_is_merged_and_the_merge_covers_both() {
    // A 2 m circle mapped from (30, 5); then its detections jump 1.6 m (a pose jump; out of
    // the association gate), so they start a candidate that is never detected in the same
    // scan as the mapped obstacle: the same object, merged, and the mapped circle grows to
    // contain both positions.
    let mut m = builder();
    let mut noise = Noise(7);
    let mut t = 0.0;
    for _ in 0..60 {
        scan(&mut m, t, &[(30.0, 5.0, 2.0)], &mut noise);
        t += 0.05;
    }
    assert_eq!((m.len(), m.counters().merged), (1, 0));
    for _ in 0..60 {
        scan(&mut m, t, &[(31.6, 5.0, 2.0)], &mut noise);
        t += 0.05;
    }
    assert_eq!(m.len(), 1);
    assert!(m.counters().merged >= 1, "{:?}", m.counters());
    let mut snap = MapSnapshot::default();
    m.snapshot(&mut snap);
    let o = snap.obstacles()[0];
    for (x, y) in [(30.0, 5.0), (31.6, 5.0)] {
        let out = outside(x, y, 2.0, (o.x, o.y, o.radius));
        assert!(
            out <= COVER_TOL_M,
            "({x}, {y}) sticks {out:.2} m out of {o:?}"
        );
    }
    // A standing track handed back by the tracker at the first position is the same
    // object again: merged, not a duplicate, and still covered.
    m.enter_standing(30.0, 5.0, &(Matrix2::identity() * 0.01), 2.0, 40);
    assert_eq!(m.len(), 1);
    m.snapshot(&mut snap);
    let o = snap.obstacles()[0];
    assert!(outside(30.0, 5.0, 2.0, (o.x, o.y, o.radius)) <= COVER_TOL_M);
    // One of a clearly different size beside it is another object.
    m.enter_standing(31.0, 5.0, &(Matrix2::identity() * 0.01), 0.5, 40);
    assert_eq!(m.len(), 2);
}

#[test]
fn cluster_of_three_stays_covered() {
    for seed in 1..=5 {
        assert_covered(
            &[(50.0, 0.0, 4.0), (53.0, 2.0, 3.0), (52.0, -2.5, 2.5)],
            seed,
        );
    }
}
