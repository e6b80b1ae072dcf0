//! Geometry on a planned path: arc length, nearest point with a moving search window, direction
//! segments (forward / reverse, split at cusps), and lateral error. Used by the path followers;
//! allocation-free (fixed arrays sized by `MAX_PATH_POINTS`).

use ipc_types::geometry::wrap_angle;
use ipc_types::{PathMsg, PathPoint, MAX_PATH_POINTS};

/// A path with precomputed arc length, owned by the controller.
#[derive(Debug, Clone)]
pub struct TrackedPath {
    /// The path as received.
    pub msg: PathMsg,
    /// Arc length at each point [m].
    pub s: [f64; MAX_PATH_POINTS],
    /// Index of the nearest point found last (the search starts here).
    pub nearest: usize,
    /// False until a path is installed.
    pub valid: bool,
}

impl Default for TrackedPath {
    fn default() -> Self {
        Self {
            msg: PathMsg::default(),
            s: [0.0; MAX_PATH_POINTS],
            nearest: 0,
            valid: false,
        }
    }
}

impl TrackedPath {
    /// Replaces the path (copies it) and resets the search.
    pub fn install(&mut self, msg: &PathMsg) {
        self.msg = *msg;
        let n = self.len();
        let pts = &self.msg.points;
        self.s[0] = 0.0;
        for i in 1..n {
            self.s[i] = self.s[i - 1] + (pts[i].x - pts[i - 1].x).hypot(pts[i].y - pts[i - 1].y);
        }
        self.nearest = 0;
        self.valid = n > 0;
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        (self.msg.count as usize).min(MAX_PATH_POINTS)
    }

    /// True when there are no points.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Point `i`.
    pub fn point(&self, i: usize) -> &PathPoint {
        &self.msg.points[i]
    }

    /// Direction of travel at point `i`: +1 forward, −1 reverse.
    pub fn direction(&self, i: usize) -> f64 {
        let p = &self.msg.points[i];
        if p.speed < 0.0 {
            -1.0
        } else if p.speed > 0.0 {
            1.0
        } else {
            // Standing points take the direction of their neighbours.
            let n = self.len();
            let mut j = i;
            while j + 1 < n && self.msg.points[j].speed == 0.0 {
                j += 1;
            }
            if self.msg.points[j].speed < 0.0 {
                -1.0
            } else {
                1.0
            }
        }
    }

    /// Last index of the direction segment that contains `i` (a cusp or the path end).
    pub fn segment_end(&self, i: usize) -> usize {
        let n = self.len();
        let d = self.direction(i);
        let mut j = i;
        while j + 1 < n && self.direction(j + 1) == d {
            j += 1;
        }
        j
    }

    /// Updates and returns the nearest point to `(x, y)`, searching a window ahead of the last
    /// one and never past the current segment's end (so a cusp is not skipped).
    pub fn update_nearest(&mut self, x: f64, y: f64) -> usize {
        let n = self.len();
        if n == 0 {
            return 0;
        }
        let end = self.segment_end(self.nearest);
        let mut best = self.nearest;
        let mut best_d = f64::INFINITY;
        let hi = (self.nearest + 80).min(end);
        for i in self.nearest..=hi {
            let p = &self.msg.points[i];
            let d = (p.x - x).hypot(p.y - y);
            if d < best_d {
                best_d = d;
                best = i;
            }
        }
        self.nearest = best;
        best
    }

    /// Signed lateral error of `(x, y)` from the path at the nearest point (left positive).
    pub fn lateral_error(&self, x: f64, y: f64) -> f64 {
        if self.is_empty() {
            return 0.0;
        }
        let p = &self.msg.points[self.nearest];
        let (s, c) = p.heading.sin_cos();
        -s * (x - p.x) + c * (y - p.y)
    }

    /// Heading error of `heading` against the path at the nearest point.
    pub fn heading_error(&self, heading: f64) -> f64 {
        if self.is_empty() {
            return 0.0;
        }
        wrap_angle(heading - self.msg.points[self.nearest].heading)
    }

    /// Arc length from `(x, y)` (projected on the nearest point) to the end of its segment [m].
    pub fn remaining_in_segment(&self, x: f64, y: f64) -> f64 {
        if self.is_empty() {
            return 0.0;
        }
        let i = self.nearest;
        let e = self.segment_end(i);
        let p = &self.msg.points[i];
        // Projection of the position on the path tangent at the nearest point.
        let (s, c) = p.heading.sin_cos();
        let along = (c * (x - p.x) + s * (y - p.y)) * self.direction(i);
        (self.s[e] - self.s[i] - along).max(0.0)
    }
}
