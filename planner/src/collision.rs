//! Static obstacles of 4.2.1 — circles (4.2) — and the truck's footprint.
//!
//! The planners see every obstacle circle inflated by the truck's size and a safety margin: the
//! footprint rectangle is covered by `n` circles along its axis ([`Cover`]), and the centre of
//! each covering circle must stay `r_obstacle + r_cover + margin` away from each obstacle centre.
//! The exact check ([`exact_clearance`]) uses [`Footprint::circle_clearance`] (signed distance of
//! the rectangle to the circle) and the distance of the rectangle's corners to the map bounds.

use ipc_types::geometry::Footprint;

/// Most covering circles.
pub const MAX_COVER_CIRCLES: usize = 8;

/// An obstacle circle (physical size).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    /// Centre X [m].
    pub x: f64,
    /// Centre Y [m].
    pub y: f64,
    /// Radius [m].
    pub r: f64,
}

/// Rectangular map bounds [m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Smallest X.
    pub x_min: f64,
    /// Largest X.
    pub x_max: f64,
    /// Smallest Y.
    pub y_min: f64,
    /// Largest Y.
    pub y_max: f64,
}

impl Bounds {
    /// `[x_min, x_max, y_min, y_max]`, as [`Footprint::box_clearance`] takes them.
    pub fn to_array(&self) -> [f64; 4] {
        [self.x_min, self.x_max, self.y_min, self.y_max]
    }
}

/// Covering circles of the footprint rectangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cover {
    /// Offsets of the circle centres ahead of the reference point along the truck's axis [m].
    pub offsets: [f64; MAX_COVER_CIRCLES],
    /// Circles in use.
    pub n: usize,
    /// Radius of each covering circle [m].
    pub radius: f64,
}

impl Cover {
    /// `n` equal circles whose union contains the rectangle of `fp`.
    pub fn new(fp: &Footprint, n: usize) -> Self {
        let n = n.clamp(1, MAX_COVER_CIRCLES);
        let len = fp.front_m + fp.rear_m;
        let seg = len / n as f64;
        let mut offsets = [0.0; MAX_COVER_CIRCLES];
        for (j, o) in offsets.iter_mut().enumerate().take(n) {
            *o = -fp.rear_m + seg * (j as f64 + 0.5);
        }
        Self {
            offsets,
            n,
            radius: ((0.5 * seg).powi(2) + fp.half_width_m.powi(2)).sqrt(),
        }
    }

    /// Centre of covering circle `j` at pose `(x, y, ψ)`.
    #[inline]
    pub fn centre(&self, j: usize, x: f64, y: f64, psi: f64) -> (f64, f64) {
        let d = self.offsets[j];
        (x + d * psi.cos(), y + d * psi.sin())
    }

    /// The smallest distance of the covering circles at pose `(x, y, ψ)` inside the bounds
    /// (negative: a circle reaches past an edge): the largest `bound_margin` for which
    /// [`Self::pose_free`] passes the bounds there.
    pub fn bound_slack(&self, x: f64, y: f64, psi: f64, b: &Bounds) -> f64 {
        (0..self.n)
            .map(|j| {
                let (cx, cy) = self.centre(j, x, y, psi);
                (cx - self.radius - b.x_min)
                    .min(b.x_max - cx - self.radius)
                    .min(cy - self.radius - b.y_min)
                    .min(b.y_max - cy - self.radius)
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// True when every covering circle, grown by `margin`, is clear of every obstacle, and lies
    /// at least `bound_margin` inside the bounds.
    #[allow(clippy::too_many_arguments)]
    pub fn pose_free(
        &self,
        x: f64,
        y: f64,
        psi: f64,
        obstacles: &[Circle],
        b: &Bounds,
        margin: f64,
        bound_margin: f64,
    ) -> bool {
        self.pose_free_sc(x, y, psi.sin_cos(), obstacles, b, margin, bound_margin)
    }

    /// [`Self::pose_free`] at a pose whose heading's `(sin ψ, cos ψ)` are given.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn pose_free_sc(
        &self,
        x: f64,
        y: f64,
        sc: (f64, f64),
        obstacles: &[Circle],
        b: &Bounds,
        margin: f64,
        bound_margin: f64,
    ) -> bool {
        let (s, c) = sc;
        for j in 0..self.n {
            let d = self.offsets[j];
            let cx = x + d * c;
            let cy = y + d * s;
            let rc = self.radius + bound_margin;
            if cx - rc < b.x_min || cx + rc > b.x_max || cy - rc < b.y_min || cy + rc > b.y_max {
                return false;
            }
            for o in obstacles {
                let rr = o.r + self.radius + margin;
                let dx = cx - o.x;
                let dy = cy - o.y;
                if dx * dx + dy * dy < rr * rr {
                    return false;
                }
            }
        }
        true
    }
}

/// Exact clearance of the footprint at `(x, y, ψ)`: the smallest signed distance to any obstacle
/// circle and to the map bounds (negative: overlap or outside) [m].
pub fn exact_clearance(
    fp: &Footprint,
    x: f64,
    y: f64,
    psi: f64,
    obstacles: &[Circle],
    b: &Bounds,
) -> f64 {
    clearance_below(fp, x, y, psi, obstacles, b, f64::INFINITY)
}

/// `min(cap, exact_clearance(..))`, exactly, skipping the obstacles whose lower bound
/// `|centre − rectangle centre| − bounding radius − r` (the footprint lies in its bounding
/// circle, and inside it the signed distance is at least that too) already reaches the running
/// minimum.
fn clearance_below(
    fp: &Footprint,
    x: f64,
    y: f64,
    psi: f64,
    obstacles: &[Circle],
    b: &Bounds,
    cap: f64,
) -> f64 {
    let (s, c) = psi.sin_cos();
    let m = fp.box_clearance_sc(x, y, s, c, b.to_array()).min(cap);
    let (rx, ry) = (x + fp.centre_offset() * c, y + fp.centre_offset() * s);
    let big_r = fp.bounding_radius();
    let mut m = m;
    for o in obstacles {
        let reach = m + big_r + o.r;
        if reach > 0.0 && (o.x - rx).powi(2) + (o.y - ry).powi(2) >= reach * reach {
            continue;
        }
        m = m.min(fp.circle_clearance(x, y, psi, o.x, o.y, o.r));
    }
    m
}

/// Smallest [`exact_clearance`] along the polyline of poses `(x, y, ψ)`, checked at every pose
/// and at interpolated poses at most `step` apart in between (heading interpolated the short way).
pub fn dense_clearance(
    fp: &Footprint,
    poses: impl Iterator<Item = (f64, f64, f64)>,
    obstacles: &[Circle],
    b: &Bounds,
    step: f64,
) -> f64 {
    let mut m = f64::INFINITY;
    let mut prev: Option<(f64, f64, f64)> = None;
    for p in poses {
        if let Some(q) = prev {
            let d = ((p.0 - q.0).powi(2) + (p.1 - q.1).powi(2)).sqrt();
            let dpsi = ipc_types::geometry::wrap_angle(p.2 - q.2);
            // Rotation moves the far corner by about 5 m per radian.
            let n = ((d.max(5.0 * dpsi.abs()) / step).ceil() as usize).max(1);
            for i in 1..n {
                let f = i as f64 / n as f64;
                m = clearance_below(
                    fp,
                    q.0 + f * (p.0 - q.0),
                    q.1 + f * (p.1 - q.1),
                    q.2 + f * dpsi,
                    obstacles,
                    b,
                    m,
                );
            }
        }
        m = clearance_below(fp, p.0, p.1, p.2, obstacles, b, m);
        prev = Some(p);
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    const FP: Footprint = Footprint {
        front_m: 4.6,
        rear_m: 0.5,
        half_width_m: 1.275,
    };

    #[test]
    fn skipping_far_obstacles_keeps_the_clearance_exact() {
        // Obstacles near, far and overlapping the footprint; the skipped ones must never be
        // the nearest: the result equals the plain minimum over every obstacle and bound.
        let b = Bounds {
            x_min: -30.0,
            x_max: 30.0,
            y_min: -20.0,
            y_max: 20.0,
        };
        let obs: Vec<Circle> = (0..40)
            .map(|i| {
                let a = i as f64 * 0.7;
                Circle {
                    x: (i as f64 * 0.37).sin() * 25.0,
                    y: a.cos() * 15.0,
                    r: 0.5 + (i % 5) as f64,
                }
            })
            .collect();
        for i in 0..400 {
            let (x, y, psi) = (
                (i as f64 * 0.13).sin() * 26.0,
                (i as f64 * 0.29).cos() * 17.0,
                i as f64 * 0.1,
            );
            let mut plain = FP.box_clearance_sc(x, y, psi.sin(), psi.cos(), b.to_array());
            for o in &obs {
                plain = plain.min(FP.circle_clearance(x, y, psi, o.x, o.y, o.r));
            }
            assert_eq!(exact_clearance(&FP, x, y, psi, &obs, &b), plain);
        }
    }

    #[test]
    fn cover_contains_the_rectangle() {
        for n in 1..=5 {
            let c = Cover::new(&FP, n);
            // Every point of the rectangle lies in some covering circle.
            for i in 0..=50 {
                for k in 0..=20 {
                    let lx = -FP.rear_m + (FP.front_m + FP.rear_m) * i as f64 / 50.0;
                    let ly = -FP.half_width_m + 2.0 * FP.half_width_m * k as f64 / 20.0;
                    let inside = (0..c.n).any(|j| (lx - c.offsets[j]).hypot(ly) <= c.radius + 1e-9);
                    assert!(inside, "n={n} point ({lx},{ly})");
                }
            }
        }
    }

    #[test]
    fn cover_free_implies_exact_clearance_at_least_margin() {
        let c = Cover::new(&FP, 3);
        let b = Bounds {
            x_min: -50.0,
            x_max: 50.0,
            y_min: -50.0,
            y_max: 50.0,
        };
        let obs = [Circle {
            x: 7.0,
            y: 3.0,
            r: 1.5,
        }];
        let mut n_free = 0;
        for i in 0..40 {
            for k in 0..16 {
                let x = -5.0 + 0.5 * i as f64;
                let psi = k as f64 * 0.4;
                if c.pose_free(x, 0.0, psi, &obs, &b, 1.0, 0.0) {
                    n_free += 1;
                    assert!(exact_clearance(&FP, x, 0.0, psi, &obs, &b) >= 1.0 - 1e-9);
                }
            }
        }
        assert!(n_free > 100);
    }
}
