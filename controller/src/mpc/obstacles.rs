//! Obstacle geometry of the low-level MPC: the single hyperplane of a static obstacle
//! (4.9)–(4.14), the planes of the moving-obstacle methods (4.15)–(4.18) and Methods 2–4 of
//! `DESIGN.md`, and the closed-form motion models of 3.7 used to predict a track.
//!
//! Every construction returns a normalised [`HalfPlane`] `n·p ≤ c` (|n| = 1), so a constraint's
//! slack is a distance in metres.

// Index loops mirror the matrix notation; NaN-rejecting negated comparisons are intended.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

use ipc_types::{MotionModel, Track};

/// The half-plane `nx X + ny Y ≤ c`, `|(nx, ny)| = 1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HalfPlane {
    /// X component of the outward normal (pointing into the forbidden side).
    pub nx: f64,
    /// Y component of the outward normal.
    pub ny: f64,
    /// Offset.
    pub c: f64,
}

impl HalfPlane {
    /// Signed distance of `(x, y)` past the plane: ≤ 0 inside the allowed side.
    #[inline]
    pub fn violation(&self, x: f64, y: f64) -> f64 {
        self.nx * x + self.ny * y - self.c
    }

    fn normalised(nx: f64, ny: f64, c: f64) -> Option<Self> {
        let l = nx.hypot(ny);
        if !(l > 1e-12) || !c.is_finite() {
            return None;
        }
        Some(Self {
            nx: nx / l,
            ny: ny / l,
            c: c / l,
        })
    }
}

/// Below this |ΔX| the line of (4.11) is treated as the vertical line of (4.13) [m]; the slope
/// form loses precision as ΔX → 0.
pub const VERTICAL_EPS: f64 = 1e-9;

/// (4.9)–(4.14): the single hyperplane of the circle `(xo, yo, r)` seen from the truck at
/// `(xg, yg)`: perpendicular to the line between them, through the intersection of that line with
/// the circle nearest the truck. `None` when the two points coincide (no direction).
pub fn static_hyperplane(xg: f64, yg: f64, xo: f64, yo: f64, r: f64) -> Option<HalfPlane> {
    // (4.9)
    let vx = xo - xg;
    let vy = yo - yg;
    let len = vx.hypot(vy);
    if !(len > 1e-12) {
        return None;
    }
    let (nx, ny) = (vx / len, vy / len);
    // Intersections of the line through both points with the circle (4.10).
    let (p1, p2) = if vx.abs() <= VERTICAL_EPS * (1.0 + vy.abs()) {
        // (4.13): vertical line x = Xo; the circle gives y = Yo ± r.
        ((xo, yo + r), (xo, yo - r))
    } else {
        // (4.11)–(4.12): y = k x + m.
        let k = vy / vx;
        let m = yg - k * xg;
        // (xo − x)² + (yo − k x − m)² = r²  →  a x² + b x + c = 0
        let a = 1.0 + k * k;
        let b = 2.0 * (k * (m - yo) - xo);
        let c = xo * xo + (m - yo) * (m - yo) - r * r;
        let disc = (b * b - 4.0 * a * c).max(0.0).sqrt();
        let x1 = (-b + disc) / (2.0 * a);
        let x2 = (-b - disc) / (2.0 * a);
        ((x1, k * x1 + m), (x2, k * x2 + m))
    };
    let d1 = (p1.0 - xg).hypot(p1.1 - yg);
    let d2 = (p2.0 - xg).hypot(p2.1 - yg);
    let (xp, yp) = if d1 <= d2 { p1 } else { p2 };
    // (4.14): nx (X − Xplane) + ny (Y − Yplane) ≤ 0
    HalfPlane::normalised(nx, ny, nx * xp + ny * yp)
}

/// (4.15)–(4.18): the plane through `p1` and `p2` with `forbidden` on its forbidden side.
/// The slope form `Y − m_c X − b_c ≤ 0` (4.15)–(4.16) is flipped when `forbidden` lies below the
/// line; when `P1X = P2X` it is the vertical `X − P1X ≤ 0` (4.17) or `−X + P1X ≤ 0` (4.18).
/// `None` when the points coincide or `forbidden` lies on the line.
pub fn plane_through(p1: (f64, f64), p2: (f64, f64), forbidden: (f64, f64)) -> Option<HalfPlane> {
    let dx = p2.0 - p1.0;
    let dy = p2.1 - p1.1;
    if dx.abs() <= VERTICAL_EPS * (1.0 + dy.abs()) {
        if dy.abs() <= VERTICAL_EPS {
            return None;
        }
        if forbidden.0 > p1.0 {
            // (4.17): allowed X ≤ P1X.
            HalfPlane::normalised(1.0, 0.0, p1.0)
        } else if forbidden.0 < p1.0 {
            // (4.18): allowed X ≥ P1X.
            HalfPlane::normalised(-1.0, 0.0, -p1.0)
        } else {
            None
        }
    } else {
        // (4.16)
        let mc = dy / dx;
        let bc = p1.1 - mc * p1.0;
        let side = forbidden.1 - mc * forbidden.0 - bc;
        if side > 0.0 {
            // Forbidden point above the line: allowed Y − m_c X − b_c ≤ 0 (4.15).
            HalfPlane::normalised(-mc, 1.0, bc)
        } else if side < 0.0 {
            HalfPlane::normalised(mc, -1.0, -bc)
        } else {
            None
        }
    }
}

/// The two tangent points from `p` to the circle `(c, r)`; `None` when `p` is inside.
pub fn tangent_points(p: (f64, f64), c: (f64, f64), r: f64) -> Option<((f64, f64), (f64, f64))> {
    let dx = c.0 - p.0;
    let dy = c.1 - p.1;
    let d2 = dx * dx + dy * dy;
    if !(d2 > r * r * (1.0 + 1e-12)) {
        return None;
    }
    // Tangent points seen from the centre: c + r (cos, sin)(base ± α), cos α = r / d.
    let d = d2.sqrt();
    let base = (-dy).atan2(-dx);
    let alpha = (r / d).acos();
    let t1 = (
        c.0 + r * (base + alpha).cos(),
        c.1 + r * (base + alpha).sin(),
    );
    let t2 = (
        c.0 + r * (base - alpha).cos(),
        c.1 + r * (base - alpha).sin(),
    );
    Some((t1, t2))
}

/// Methods 1 and 3: the plane from `p1` tangent to the rear (`front = false`, Method 1, 4.15–4.18)
/// or the front (`front = true`, Method 3) of the forbidden circle `(c, r)` moving along
/// `heading`. The whole circle lies on the forbidden side. `None` when `p1` is inside the circle.
pub fn tangent_plane(
    p1: (f64, f64),
    c: (f64, f64),
    r: f64,
    heading: f64,
    front: bool,
) -> Option<HalfPlane> {
    let (t1, t2) = tangent_points(p1, c, r)?;
    let (s, co) = heading.sin_cos();
    let along = |t: (f64, f64)| (t.0 - c.0) * co + (t.1 - c.1) * s;
    let pick_first = if front {
        along(t1) >= along(t2)
    } else {
        along(t1) <= along(t2)
    };
    let t = if pick_first { t1 } else { t2 };
    plane_through(p1, t, c)
}

/// The plane `pl` tangent to the circle (c, r), turned so that it no longer pushes the allowed
/// side along `heading` (the obstacle's direction of travel, where it would follow the truck):
/// the normal's component along the heading is removed when the plane pushes that way. Planes
/// that push against the travel, or straight across it, are returned unchanged.
pub fn without_push_along(pl: HalfPlane, c: (f64, f64), r: f64, heading: f64) -> HalfPlane {
    let (hs, hc) = heading.sin_cos();
    // The normal points into the forbidden side: the allowed side is pushed along −n.
    let a = pl.nx * hc + pl.ny * hs;
    let (mx, my) = (pl.nx - a * hc, pl.ny - a * hs);
    let norm = mx.hypot(my);
    if a < 0.0 && norm > 1e-6 {
        let (nx, ny) = (mx / norm, my / norm);
        HalfPlane {
            nx,
            ny,
            c: nx * c.0 + ny * c.1 - r,
        }
    } else {
        pl
    }
}

/// Method 2: the plane along the obstacle's direction of motion, tangent to its forbidden circle
/// on the side `side` (+1: left of the motion, −1: right), the truck's side.
pub fn yield_plane(c: (f64, f64), r: f64, heading: f64, side: f64) -> Option<HalfPlane> {
    let (s, co) = heading.sin_cos();
    // Left normal of the motion.
    let (lx, ly) = (-s, co);
    let sd = if side >= 0.0 { 1.0 } else { -1.0 };
    let t = (c.0 + sd * r * lx, c.1 + sd * r * ly);
    plane_through(t, (t.0 + co, t.1 + s), c)
}

/// Position and heading of `track` after `t` seconds, by its motion model (3.11)–(3.13) in closed
/// form.
pub fn predict(track: &Track, t: f64) -> (f64, f64, f64) {
    match track.model {
        MotionModel::ConstantPosition => (track.x, track.y, track.heading),
        MotionModel::ConstantVelocity => {
            let (s, c) = track.heading.sin_cos();
            (
                track.x + track.speed * c * t,
                track.y + track.speed * s * t,
                track.heading,
            )
        }
        MotionModel::CoordinatedTurn => {
            let w = track.turn_rate;
            let v = track.speed;
            let h0 = track.heading;
            if w.abs() < 1e-6 {
                let (s, c) = h0.sin_cos();
                (track.x + v * c * t, track.y + v * s * t, h0)
            } else {
                let h = h0 + w * t;
                (
                    track.x + v / w * (h.sin() - h0.sin()),
                    track.y - v / w * (h.cos() - h0.cos()),
                    h,
                )
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vector_form(xg: f64, yg: f64, xo: f64, yo: f64, r: f64) -> HalfPlane {
        let l = (xo - xg).hypot(yo - yg);
        let (nx, ny) = ((xo - xg) / l, (yo - yg) / l);
        HalfPlane {
            nx,
            ny,
            c: nx * (xo - r * nx) + ny * (yo - r * ny),
        }
    }

    #[test]
    fn static_plane_matches_vector_form_in_all_directions_and_vertical_cases() {
        for i in 0..72 {
            let a = i as f64 * 5f64.to_radians();
            for &(d, r) in &[(10.0, 3.0), (2.0, 3.0), (50.0, 0.5)] {
                let (xg, yg) = (1.5, -2.0);
                let (xo, yo) = (xg + d * a.cos(), yg + d * a.sin());
                let p = static_hyperplane(xg, yg, xo, yo, r).unwrap();
                let q = vector_form(xg, yg, xo, yo, r);
                assert!((p.nx - q.nx).abs() < 1e-9 && (p.ny - q.ny).abs() < 1e-9);
                assert!((p.c - q.c).abs() < 1e-7, "a={a} d={d}: {p:?} {q:?}");
                // Obstacle centre is forbidden, the truck is allowed when outside.
                assert!(p.violation(xo, yo) > 0.0);
                if d > r {
                    assert!((p.violation(xg, yg) + (d - r)).abs() < 1e-7);
                }
            }
        }
        // Exact vertical line (4.13): obstacle straight above and below.
        let p = static_hyperplane(3.0, 0.0, 3.0, 10.0, 2.0).unwrap();
        assert_eq!((p.nx, p.ny), (0.0, 1.0));
        assert!((p.c - 8.0).abs() < 1e-12);
        let p = static_hyperplane(3.0, 0.0, 3.0, -10.0, 2.0).unwrap();
        assert_eq!((p.nx, p.ny), (0.0, -1.0));
        assert!((p.c - 8.0).abs() < 1e-12);
        assert!(static_hyperplane(1.0, 1.0, 1.0, 1.0, 2.0).is_none());
    }

    #[test]
    fn without_push_along_removes_only_the_push_along_the_travel() {
        // Obstacle at (10, 0) r 2, truck at the origin: the plane pushes the truck towards −X.
        let pl = static_hyperplane(0.0, 0.0, 10.0, 0.0, 2.0).unwrap();
        // Moving diagonally towards the truck: pushed along its travel → turned across it.
        let h = 0.75 * std::f64::consts::PI;
        let q = without_push_along(pl, (10.0, 0.0), 2.0, h);
        assert!((q.nx * h.cos() + q.ny * h.sin()).abs() < 1e-9, "{q:?}");
        assert!((q.nx.hypot(q.ny) - 1.0).abs() < 1e-9);
        assert!((q.violation(10.0, 0.0) - 2.0).abs() < 1e-9);
        // Moving towards +X (away): unchanged.
        let q = without_push_along(pl, (10.0, 0.0), 2.0, 0.0);
        assert_eq!((q.nx, q.ny, q.c), (pl.nx, pl.ny, pl.c));
    }

    #[test]
    fn plane_through_points_and_vertical_special_cases() {
        // Slope form: line y = x, forbidden point above.
        let p = plane_through((0.0, 0.0), (1.0, 1.0), (0.0, 5.0)).unwrap();
        assert!(p.violation(0.0, 5.0) > 0.0 && p.violation(5.0, 0.0) < 0.0);
        assert!((p.violation(0.0, 1.0) - 1.0 / 2f64.sqrt()).abs() < 1e-12);
        // Forbidden point below: flipped.
        let p = plane_through((0.0, 0.0), (1.0, 1.0), (5.0, 0.0)).unwrap();
        assert!(p.violation(5.0, 0.0) > 0.0 && p.violation(0.0, 5.0) < 0.0);
        // (4.17): vertical, forbidden to the right → X ≤ P1X.
        let p = plane_through((4.0, 0.0), (4.0, 3.0), (6.0, 1.0)).unwrap();
        assert_eq!((p.nx, p.ny, p.c), (1.0, 0.0, 4.0));
        // (4.18): vertical, forbidden to the left → X ≥ P1X.
        let p = plane_through((4.0, 0.0), (4.0, -3.0), (1.0, 1.0)).unwrap();
        assert_eq!((p.nx, p.ny, p.c), (-1.0, 0.0, -4.0));
        assert!(plane_through((1.0, 1.0), (1.0, 1.0), (0.0, 0.0)).is_none());
    }

    #[test]
    fn tangent_planes_keep_the_whole_circle_forbidden() {
        let c = (20.0, 10.0);
        let r = 3.0;
        let heading = -std::f64::consts::FRAC_PI_2; // moving towards -Y
        for front in [false, true] {
            let p = tangent_plane((10.0, 0.0), c, r, heading, front).unwrap();
            // Tangent: the centre is exactly r past the plane.
            assert!((p.violation(c.0, c.1) - r).abs() < 1e-9);
            // The tangent point lies on the rear (+Y) or the front (-Y) side of the centre.
            let t = (c.0 - r * p.nx, c.1 - r * p.ny);
            let along = -(t.1 - c.1); // projection on the heading (0, -1)
            if front {
                assert!(along > 0.0);
            } else {
                assert!(along < 0.0);
            }
            // P1 lies on the plane.
            assert!(p.violation(10.0, 0.0).abs() < 1e-9);
        }
        assert!(tangent_plane((20.0, 9.0), c, r, heading, true).is_none());
    }

    #[test]
    fn yield_plane_is_parallel_to_motion_on_the_truck_side() {
        // Obstacle crossing downwards at x = 20: a vertical plane x ≤ 20 − r (case 4.17).
        let p = yield_plane((20.0, 10.0), 3.0, -std::f64::consts::FRAC_PI_2, -1.0).unwrap();
        assert!((p.nx - 1.0).abs() < 1e-12 && p.ny.abs() < 1e-12);
        assert!((p.c - 17.0).abs() < 1e-9);
        // Oncoming along -X at y = 0.5, truck to the right (y < 0): plane y ≤ 0.5 - r.
        let p = yield_plane((30.0, 0.5), 3.0, std::f64::consts::PI, 1.0).unwrap();
        assert!(p.violation(0.0, -2.6) < 0.0 && p.violation(0.0, -2.4) > 0.0);
    }

    #[test]
    fn motion_models_closed_form() {
        let t = Track {
            x: 1.0,
            y: 2.0,
            heading: 0.3,
            speed: 4.0,
            turn_rate: 0.5,
            radius: 1.0,
            model: MotionModel::CoordinatedTurn,
            ..Default::default()
        };
        // Integrate (3.13) numerically and compare.
        let (mut x, mut y, mut h) = (t.x, t.y, t.heading);
        let dt = 1e-4;
        for _ in 0..30_000 {
            x += t.speed * h.cos() * dt;
            y += t.speed * h.sin() * dt;
            h += t.turn_rate * dt;
        }
        let (px, py, ph) = predict(&t, 3.0);
        assert!((px - x).abs() < 1e-2 && (py - y).abs() < 1e-2 && (ph - h).abs() < 1e-9);
        let cv = Track {
            model: MotionModel::ConstantVelocity,
            ..t
        };
        let (px, py, _) = predict(&cv, 2.0);
        assert!((px - (1.0 + 8.0 * 0.3f64.cos())).abs() < 1e-12);
        assert!((py - (2.0 + 8.0 * 0.3f64.sin())).abs() < 1e-12);
        let cp = Track {
            model: MotionModel::ConstantPosition,
            ..t
        };
        assert_eq!(predict(&cp, 5.0), (1.0, 2.0, 0.3));
    }
}
