//! Reference selection for the low-level MPC (4.3.5): the nearest point on the planned path plus a
//! speed-dependent look-ahead gives the start of the reference; from there the reference follows
//! the path's own timing (`PathPoint::t`), one sample per prediction step.
//!
//! A path that changes direction (the planner's reverse motions) is split into direction
//! segments at its cusps: the points where the speed is zero between a forward and a reverse
//! stretch (or, without such a point, the slower of the two points the sign changes between).
//! Consecutive segments share their cusp point. The nearest-point search, the look-ahead and the
//! timed samples are confined to one segment `[lo, hi]`, so the reference stops at the cusp
//! (speed 0 there, never past it) and the truck only turns back once the MPC moves on to the
//! next segment. Speeds are signed: negative in reverse.

use ipc_types::geometry::wrap_angle;
use ipc_types::{PathMsg, MAX_PATH_POINTS};

/// Speed used to time a path whose own times are not increasing [m/s].
pub const MIN_TIMING_SPEED: f64 = 0.5;

/// The point's signed speed (negative in reverse), 0 when not finite.
fn speed_of(p: &ipc_types::PathPoint) -> f64 {
    if p.speed.is_finite() {
        p.speed
    } else {
        0.0
    }
}

/// The point's speed on the side of zero of a segment in direction `dir` (a standing point's
/// speed may carry the estimate's noise with the other sign).
fn speed_along(p: &ipc_types::PathPoint, dir: i8) -> f64 {
    if dir < 0 {
        speed_of(p).min(0.0)
    } else {
        speed_of(p).max(0.0)
    }
}

/// Sign of a path point's speed: +1 forward, −1 reverse, 0 standing (or not finite).
fn sign_of(p: &ipc_types::PathPoint) -> i8 {
    if p.speed > 0.0 {
        1
    } else if p.speed < 0.0 {
        -1
    } else {
        0
    }
}

/// One reference sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RefPoint {
    /// X [m].
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Heading [rad] (unwrapped by the caller when needed).
    pub heading: f64,
    /// Speed [m/s].
    pub speed: f64,
    /// Curvature [1/m].
    pub curvature: f64,
}

fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

/// The path being followed, with its cumulative arc length (filled once per new path).
#[derive(Debug, Clone)]
pub struct PathCache {
    s: [f64; MAX_PATH_POINTS],
    /// Time of each point: the path's own `t`, or (when that is not increasing) derived from
    /// the arc length and the speed profile.
    t: [f64; MAX_PATH_POINTS],
    count: usize,
    request_id: u64,
    seq: u64,
    first: (f64, f64),
    /// First point of each direction segment (`seg_start[0] = 0`; a cusp is the start of the
    /// segment after it and the end of the one before).
    seg_start: [usize; MAX_PATH_POINTS],
    /// Direction of each segment: +1 forward, −1 reverse.
    seg_dir: [i8; MAX_PATH_POINTS],
    n_segments: usize,
    /// True when the cached path has at least two points and increasing times.
    pub valid: bool,
}

impl Default for PathCache {
    fn default() -> Self {
        Self {
            s: [0.0; MAX_PATH_POINTS],
            t: [0.0; MAX_PATH_POINTS],
            count: 0,
            request_id: u64::MAX,
            seq: u64::MAX,
            first: (f64::NAN, f64::NAN),
            seg_start: [0; MAX_PATH_POINTS],
            seg_dir: [1; MAX_PATH_POINTS],
            n_segments: 0,
            valid: false,
        }
    }
}

/// One direction segment of the cached path: points `lo..=hi`, direction `dir`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Segment {
    /// First point.
    pub lo: usize,
    /// Last point (a cusp, or the path's end).
    pub hi: usize,
    /// +1 forward, −1 reverse.
    pub dir: i8,
    /// True for the path's last segment (it ends at the goal, not at a cusp).
    pub last: bool,
}

/// Result of the nearest-point search.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Nearest {
    /// Segment index `i` (between points `i` and `i + 1`).
    pub segment: usize,
    /// Fraction along the segment.
    pub frac: f64,
    /// Arc length of the projection [m].
    pub s: f64,
    /// Signed lateral distance, left of the path positive [m].
    pub lateral: f64,
}

impl PathCache {
    /// Refreshes the cache when `path` differs from the cached one; true when it did.
    pub fn update(&mut self, path: &PathMsg) -> bool {
        let pts = path.points();
        let first = pts
            .first()
            .map(|p| (p.x, p.y))
            .unwrap_or((f64::NAN, f64::NAN));
        if path.request_id == self.request_id
            && path.header.seq == self.seq
            && pts.len() == self.count
            && first == self.first
        {
            return false;
        }
        self.request_id = path.request_id;
        self.seq = path.header.seq;
        self.count = pts.len();
        self.first = first;
        self.valid = pts.len() >= 2;
        let mut s = 0.0;
        let mut times_ok = true;
        for (i, p) in pts.iter().enumerate() {
            if i > 0 {
                let q = &pts[i - 1];
                s += (p.x - q.x).hypot(p.y - q.y);
                if p.t.partial_cmp(&q.t) != Some(core::cmp::Ordering::Greater) {
                    times_ok = false;
                }
            }
            if !(p.x.is_finite() && p.y.is_finite() && p.heading.is_finite()) {
                self.valid = false;
            }
            self.s[i] = s;
        }
        if times_ok && pts.iter().all(|p| p.t.is_finite()) {
            for (i, p) in pts.iter().enumerate() {
                self.t[i] = p.t;
            }
        } else {
            // Timing from the speed profile, at least MIN_TIMING_SPEED so a point with zero
            // speed (the start, the goal) does not stop the reference.
            self.t[0] = 0.0;
            for i in 1..pts.len() {
                let v = 0.5 * (speed_of(&pts[i]).abs() + speed_of(&pts[i - 1]).abs());
                self.t[i] = self.t[i - 1] + (self.s[i] - self.s[i - 1]) / v.max(MIN_TIMING_SPEED);
            }
        }
        self.split_segments(pts);
        true
    }

    /// Direction segments of `pts` (see the module doc).
    fn split_segments(&mut self, pts: &[ipc_types::PathPoint]) {
        let n = pts.len();
        self.n_segments = 1;
        self.seg_start[0] = 0;
        // Direction of the first moving point (a path standing throughout is forward).
        let mut dir = pts.iter().map(sign_of).find(|&d| d != 0).unwrap_or(1);
        self.seg_dir[0] = dir;
        // The first standing point after the last one moving in `dir`.
        let mut first_zero: Option<usize> = None;
        for (i, p) in pts.iter().enumerate() {
            let d = sign_of(p);
            if d == dir {
                first_zero = None;
            } else if d == 0 {
                if first_zero.is_none() && i > 0 {
                    first_zero = Some(i);
                }
            } else {
                // The direction changes: the cusp is the standing point between, or the slower
                // of the two points the sign changes between.
                let cusp = match first_zero {
                    Some(z) => z,
                    None if i > 0 && pts[i - 1].speed.abs() <= p.speed.abs() => i - 1,
                    None => i,
                };
                let last = self.n_segments - 1;
                if cusp > self.seg_start[last] {
                    self.seg_start[self.n_segments] = cusp.min(n - 1);
                    self.seg_dir[self.n_segments] = d;
                    self.n_segments += 1;
                } else if last > 0 && self.seg_dir[last - 1] == d {
                    // A one-point "segment" (a single point with the other sign): no change of
                    // direction at all.
                    self.n_segments -= 1;
                } else {
                    // The segment so far has no length (a standing start whose speed's sign is
                    // the estimate's noise): it takes the new direction.
                    self.seg_dir[last] = d;
                }
                dir = d;
                first_zero = None;
            }
        }
    }

    /// Number of direction segments (1 for a path without cusps).
    pub fn segment_count(&self) -> usize {
        self.n_segments
    }

    /// Direction segment `k` (clamped to the last one).
    pub fn segment(&self, k: usize) -> Segment {
        let k = k.min(self.n_segments.saturating_sub(1));
        let last = k + 1 >= self.n_segments;
        let hi = if last {
            self.count.saturating_sub(1)
        } else {
            self.seg_start[k + 1]
        };
        Segment {
            lo: self.seg_start[k],
            hi,
            dir: self.seg_dir[k],
            last,
        }
    }

    /// Total arc length [m].
    pub fn length(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.s[self.count - 1]
        }
    }

    /// Arc length of point `i`.
    pub fn s_at(&self, i: usize) -> f64 {
        self.s[i.min(self.count.saturating_sub(1))]
    }

    /// The whole path as one span (for callers that do not follow direction segments).
    pub fn whole(&self) -> Segment {
        Segment {
            lo: 0,
            hi: self.count.saturating_sub(1),
            dir: self.seg_dir[0],
            last: true,
        }
    }

    /// Nearest point of the span `seg` of the path to `(x, y)` (projection on the nearest line
    /// piece between two of its points).
    pub fn nearest(&self, path: &PathMsg, seg: Segment, x: f64, y: f64) -> Nearest {
        let pts = &path.points()[..self.count.min(path.points().len())];
        let hi = seg.hi.min(pts.len().saturating_sub(1));
        let mut best = Nearest {
            segment: seg.lo,
            s: if seg.lo < hi { self.s[seg.lo] } else { 0.0 },
            ..Nearest::default()
        };
        let mut best_d2 = f64::INFINITY;
        for i in seg.lo..hi {
            let (a, b) = (&pts[i], &pts[i + 1]);
            let (dx, dy) = (b.x - a.x, b.y - a.y);
            let l2 = dx * dx + dy * dy;
            let f = if l2 > 1e-12 {
                (((x - a.x) * dx + (y - a.y) * dy) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let (px, py) = (a.x + f * dx, a.y + f * dy);
            let d2 = (x - px).powi(2) + (y - py).powi(2);
            if d2 < best_d2 {
                best_d2 = d2;
                let l = l2.sqrt();
                let cross = if l > 1e-9 {
                    (dx * (y - a.y) - dy * (x - a.x)) / l
                } else {
                    0.0
                };
                best = Nearest {
                    segment: i,
                    frac: f,
                    s: self.s[i] + f * l,
                    lateral: cross.signum() * d2.sqrt(),
                };
            }
        }
        best
    }

    /// Path time at arc length `s` (interpolated), within the span `seg`.
    pub fn time_at_s(&self, path: &PathMsg, seg: Segment, s: f64) -> f64 {
        let pts = path.points();
        let n = self.count.min(pts.len());
        if n == 0 {
            return 0.0;
        }
        let (mut lo, mut hi) = (seg.lo.min(n - 1), seg.hi.min(n - 1));
        if s <= self.s[lo] {
            return self.t[lo];
        }
        // Binary search for the line piece.
        if s >= self.s[hi] {
            return self.t[hi];
        }
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if self.s[mid] <= s {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let ds = self.s[hi] - self.s[lo];
        let f = if ds > 1e-12 {
            (s - self.s[lo]) / ds
        } else {
            0.0
        };
        self.t[lo] + f * (self.t[hi] - self.t[lo])
    }

    /// The path sample at path time `t` within the span `seg` (interpolated; its end point,
    /// standing, beyond its end: the goal, or the cusp where the truck changes direction). The
    /// speed keeps to the segment's side of zero.
    pub fn sample_at_time(&self, path: &PathMsg, seg: Segment, t: f64) -> RefPoint {
        let pts = path.points();
        let n = self.count.min(pts.len());
        if n == 0 {
            return RefPoint::default();
        }
        let (mut lo, mut hi) = (seg.lo.min(n - 1), seg.hi.min(n - 1));
        let last = &pts[hi];
        if t >= self.t[hi] {
            return RefPoint {
                x: last.x,
                y: last.y,
                heading: last.heading,
                speed: 0.0,
                curvature: last.curvature,
            };
        }
        if t <= self.t[lo] {
            let p = &pts[lo];
            return RefPoint {
                x: p.x,
                y: p.y,
                heading: p.heading,
                speed: speed_along(p, seg.dir),
                curvature: finite_or_zero(p.curvature),
            };
        }
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if self.t[mid] <= t {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let (a, b) = (&pts[lo], &pts[hi]);
        let dt = self.t[hi] - self.t[lo];
        let f = if dt > 1e-12 {
            (t - self.t[lo]) / dt
        } else {
            0.0
        };
        let (ca, cb) = (finite_or_zero(a.curvature), finite_or_zero(b.curvature));
        RefPoint {
            x: a.x + f * (b.x - a.x),
            y: a.y + f * (b.y - a.y),
            heading: a.heading + f * wrap_angle(b.heading - a.heading),
            speed: speed_along(a, seg.dir)
                + f * (speed_along(b, seg.dir) - speed_along(a, seg.dir)),
            curvature: ca + f * (cb - ca),
        }
    }

    /// Point `i` as a reference sample.
    pub fn point(&self, path: &PathMsg, i: usize) -> RefPoint {
        let p = &path.points()[i.min(self.count.saturating_sub(1))];
        RefPoint {
            x: p.x,
            y: p.y,
            heading: p.heading,
            speed: p.speed,
            curvature: p.curvature,
        }
    }

    /// Number of cached points.
    pub fn count(&self) -> usize {
        self.count
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::PathPoint;

    fn straight(n: usize) -> PathMsg {
        let mut p = PathMsg {
            count: n as u32,
            request_id: 1,
            ..Default::default()
        };
        for i in 0..n {
            p.points[i] = PathPoint {
                t: i as f64,
                x: 2.0 * i as f64,
                y: 0.0,
                heading: 0.0,
                speed: 2.0,
                curvature: 0.0,
            };
        }
        p
    }

    #[test]
    fn nearest_and_timing_on_a_straight_path() {
        let p = straight(20);
        let mut c = PathCache::default();
        c.update(&p);
        assert!(c.valid);
        let w = c.whole();
        let n = c.nearest(&p, w, 5.0, 1.5);
        assert!((n.s - 5.0).abs() < 1e-12 && (n.lateral - 1.5).abs() < 1e-12);
        let n = c.nearest(&p, w, 5.0, -0.5);
        assert!((n.lateral + 0.5).abs() < 1e-12);
        assert!((c.time_at_s(&p, w, 5.0) - 2.5).abs() < 1e-12);
        let r = c.sample_at_time(&p, w, 2.5);
        assert!((r.x - 5.0).abs() < 1e-12);
        let end = c.sample_at_time(&p, w, 100.0);
        assert_eq!((end.x, end.speed), (38.0, 0.0));
    }

    #[test]
    fn a_path_with_cusps_splits_into_direction_segments_that_share_the_cusp() {
        // Forward 0..=4 (standing start), cusp at 5 (speed −0.0, as the planner writes it),
        // reverse 6..=9, a sign change without a standing point between 9 and 10, forward to
        // the end, which stands.
        let speeds = [
            0.0, 1.0, 2.0, 2.0, 1.0, -0.0, -1.0, -2.0, -1.0, -0.2, 0.5, 1.0, 1.0, 0.0,
        ];
        let mut p = straight(speeds.len());
        for (i, v) in speeds.iter().enumerate() {
            p.points[i].speed = *v;
        }
        let mut c = PathCache::default();
        assert!(c.update(&p));
        assert!(!c.update(&p), "the same path again is not new");
        assert_eq!(c.segment_count(), 3);
        let seg = |lo, hi, dir, last| Segment { lo, hi, dir, last };
        assert_eq!(c.segment(0), seg(0, 5, 1, false));
        assert_eq!(c.segment(1), seg(5, 9, -1, false));
        assert_eq!(c.segment(2), seg(9, 13, 1, true));
        assert_eq!(c.segment(7), c.segment(2));
        // The reference stops at the cusp, standing, and never runs past it.
        let s0 = c.segment(0);
        let end = c.sample_at_time(&p, s0, 1e3);
        assert_eq!((end.x, end.speed), (p.points[5].x, 0.0));
        assert!((c.time_at_s(&p, s0, 1e3) - p.points[5].t).abs() < 1e-12);
        // Nearest points are searched in the segment only.
        let n = c.nearest(&p, c.segment(1), 0.0, 0.0);
        assert!((n.s - c.s_at(5)).abs() < 1e-12);
        // Reverse samples keep their sign.
        assert!(c.sample_at_time(&p, c.segment(1), p.points[7].t).speed < 0.0);
        // A standing start whose speed has the other sign (the estimate's noise), and a single
        // point of the other sign inside a segment: no cusp.
        for (i, v) in [0.003, -1.0, -2.0, -1e-7, -2.0, -0.0].iter().enumerate() {
            p.points[i].speed = *v;
        }
        p.count = 6;
        p.header.seq += 1;
        assert!(c.update(&p));
        assert_eq!(c.segment_count(), 1);
        assert_eq!(c.segment(0), seg(0, 5, -1, true));
        for (i, v) in [1.0, 2.0, -0.1, 2.0, 1.0, 0.0].iter().enumerate() {
            p.points[i].speed = *v;
        }
        p.header.seq += 1;
        assert!(c.update(&p));
        assert_eq!(c.segment_count(), 1);
        assert_eq!(c.segment(0), seg(0, 5, 1, true));
    }

    #[test]
    fn path_without_times_is_timed_from_its_speeds() {
        let mut p = straight(20);
        for i in 0..20 {
            p.points[i].t = 0.0;
        }
        let mut c = PathCache::default();
        c.update(&p);
        assert!(c.valid);
        // 2 m segments at 2 m/s: one second each, as the path's own times were.
        let w = c.whole();
        assert!((c.time_at_s(&p, w, 5.0) - 2.5).abs() < 1e-12);
        assert!((c.sample_at_time(&p, w, 2.5).x - 5.0).abs() < 1e-12);
    }
}
