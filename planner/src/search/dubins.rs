//! Dubins paths (shortest paths of a forward-driving car with a bounded turning radius: the six
//! words LSL, RSR, LSR, RSL, RLR, LRL), driven forward or entirely in reverse: the analytic
//! expansion and the shortcuts of the hybrid A* search. Re-exported from [`super`].

use super::{arc, Segment};
use std::f64::consts::PI;

fn m2pi(a: f64) -> f64 {
    a.rem_euclid(2.0 * PI)
}

/// Shortest Dubins path (turning radius `r`) from `a` to `b`, driven forward (`dir = 1`) or
/// entirely in reverse (`dir = −1`: a forward Dubins path between the poses turned by π).
/// Each candidate word is verified by integration; `None` if none ends at `b`.
pub fn dubins(a: (f64, f64, f64), b: (f64, f64, f64), r: f64, dir: f64) -> Option<[Segment; 3]> {
    let (a2, b2) = if dir < 0.0 {
        (a.2 + PI, b.2 + PI)
    } else {
        (a.2, b.2)
    };
    let dx = b.0 - a.0;
    let dy = b.1 - a.1;
    let d = dx.hypot(dy) / r;
    let th = dy.atan2(dx);
    let al = m2pi(a2 - th);
    let be = m2pi(b2 - th);
    let (sa, ca, sb, cb) = (al.sin(), al.cos(), be.sin(), be.cos());
    let cab = (al - be).cos();
    // (t, p, q, word) with word letters L = +1, S = 0, R = −1.
    let mut cands: [(f64, f64, f64, [f64; 3]); 6] = [(f64::NAN, 0.0, 0.0, [0.0; 3]); 6];
    // LSL
    let p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb);
    if p2 >= 0.0 {
        let tmp = (cb - ca).atan2(d + sa - sb);
        cands[0] = (m2pi(-al + tmp), p2.sqrt(), m2pi(be - tmp), [1.0, 0.0, 1.0]);
    }
    // RSR
    let p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa);
    if p2 >= 0.0 {
        let tmp = (ca - cb).atan2(d - sa + sb);
        cands[1] = (
            m2pi(al - tmp),
            p2.sqrt(),
            m2pi(-be + tmp),
            [-1.0, 0.0, -1.0],
        );
    }
    // LSR
    let p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb);
    if p2 >= 0.0 {
        let p = p2.sqrt();
        let tmp = (-ca - cb).atan2(d + sa + sb) - (-2.0f64).atan2(p);
        cands[2] = (m2pi(-al + tmp), p, m2pi(-m2pi(be) + tmp), [1.0, 0.0, -1.0]);
    }
    // RSL
    let p2 = d * d - 2.0 + 2.0 * cab - 2.0 * d * (sa + sb);
    if p2 >= 0.0 {
        let p = p2.sqrt();
        let tmp = (ca + cb).atan2(d - sa - sb) - 2.0f64.atan2(p);
        cands[3] = (m2pi(al - tmp), p, m2pi(be - tmp), [-1.0, 0.0, 1.0]);
    }
    // RLR
    let tmp = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0;
    if tmp.abs() <= 1.0 {
        let p = m2pi(2.0 * PI - tmp.acos());
        let t = m2pi(al - (ca - cb).atan2(d - sa + sb) + p / 2.0);
        cands[4] = (t, p, m2pi(al - be - t + p), [-1.0, 1.0, -1.0]);
    }
    // LRL
    let tmp = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0;
    if tmp.abs() <= 1.0 {
        let p = m2pi(2.0 * PI - tmp.acos());
        let t = m2pi(-al - (ca - cb).atan2(d + sa - sb) + p / 2.0);
        cands[5] = (t, p, m2pi(m2pi(be) - al - t + p), [1.0, -1.0, 1.0]);
    }
    let mut best: Option<(f64, [Segment; 3])> = None;
    for (t, p, q, w) in cands {
        if !t.is_finite() {
            continue;
        }
        let len = (t + p + q) * r;
        if best.as_ref().is_some_and(|b| b.0 <= len) {
            continue;
        }
        let lens = [t * r, p * r, q * r];
        let mut segs = [Segment {
            dir,
            kappa: 0.0,
            length: 0.0,
        }; 3];
        for i in 0..3 {
            // Turning left while reversing with heading + π means kappa of the reversed truck
            // has the opposite sign seen from the truck's own heading.
            segs[i] = Segment {
                dir,
                kappa: w[i] / r * if dir < 0.0 { -1.0 } else { 1.0 },
                length: lens[i],
            };
        }
        // Verify by integration.
        let mut e = a;
        for sg in &segs {
            e = arc(e.0, e.1, e.2, sg.kappa, sg.dir * sg.length);
        }
        let ok = (e.0 - b.0).hypot(e.1 - b.1) < 1e-6 * (1.0 + r)
            && ipc_types::geometry::wrap_angle(e.2 - b.2).abs() < 1e-6;
        if ok {
            best = Some((len, segs));
        }
    }
    best.map(|b| b.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The end of `segs` driven from `a` in 1 mm steps of the kinematics (x' = dir cos ψ,
    /// y' = dir sin ψ, ψ' = dir κ, midpoint rule), independent of [`arc`] and of the check
    /// inside [`dubins`].
    fn drive(a: (f64, f64, f64), segs: &[Segment]) -> (f64, f64, f64) {
        let (mut x, mut y, mut psi) = a;
        for sg in segs {
            let n = (sg.length / 1e-3).ceil().max(1.0) as usize;
            let ds = sg.dir * sg.length / n as f64;
            for _ in 0..n {
                let mid = psi + 0.5 * sg.kappa * ds;
                x += ds * mid.cos();
                y += ds * mid.sin();
                psi += sg.kappa * ds;
            }
        }
        (x, y, psi)
    }

    #[test]
    fn dubins_finds_paths_for_many_poses_and_they_end_at_the_goal() {
        let r = 6.0;
        for i in 0..12 {
            for j in 0..12 {
                for dir in [1.0, -1.0] {
                    let a = (0.0, 0.0, i as f64 * 0.5);
                    let b = (10.0 + j as f64, -5.0 + j as f64, j as f64 * 0.55);
                    // A Dubins path exists between any two poses: every query must succeed.
                    let segs = dubins(a, b, r, dir)
                        .unwrap_or_else(|| panic!("no path from {a:?} to {b:?}, dir {dir}"));
                    for sg in &segs {
                        assert_eq!(sg.dir, dir, "{segs:?}");
                        assert!(sg.length >= 0.0 && sg.length.is_finite(), "{segs:?}");
                        assert!(sg.kappa.abs() <= 1.0 / r + 1e-12, "{segs:?}");
                    }
                    let len: f64 = segs.iter().map(|q| q.length).sum();
                    let chord = (b.0 - a.0).hypot(b.1 - a.1);
                    assert!(
                        len >= chord - 1e-9,
                        "{len} m shorter than the chord {chord} m"
                    );
                    let e = drive(a, &segs);
                    let pos = (e.0 - b.0).hypot(e.1 - b.1);
                    let head = ipc_types::geometry::wrap_angle(e.2 - b.2).abs();
                    assert!(
                        pos < 1e-4 && head < 1e-6,
                        "{a:?} -> {b:?} dir {dir}: ends at {e:?}, {pos} m and {head} rad off"
                    );
                }
            }
        }
    }

    #[test]
    fn dubins_straight_line_is_a_straight_segment() {
        let s = dubins((0.0, 0.0, 0.0), (20.0, 0.0, 0.0), 5.0, 1.0).unwrap();
        let len: f64 = s.iter().map(|q| q.length).sum();
        assert!((len - 20.0).abs() < 1e-9);
        let s = dubins((0.0, 0.0, 0.0), (-20.0, 0.0, 0.0), 5.0, -1.0).unwrap();
        let len: f64 = s.iter().map(|q| q.length).sum();
        assert!((len - 20.0).abs() < 1e-9);
    }
}
