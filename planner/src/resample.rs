//! The planned path as a [`PathMsg`]: a densely timed path resampled into the message's
//! points ([`write_timed`]). Its items are re-exported from the crate root.

use crate::warm::TimedSample;
use ipc_types::geometry::wrap_angle;
use ipc_types::msg::{PathMsg, PathPoint, MAX_PATH_POINTS};

/// Travelled distance along `p` [m].
pub(crate) fn path_length(p: &[TimedSample]) -> f64 {
    p.windows(2)
        .map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y))
        .sum()
}

/// True when the acceleration of the piece starting at sample `i` differs from the previous one.
fn accel_change(p: &[TimedSample], i: usize) -> bool {
    let a = |j: usize| {
        let dt = p[j + 1].t - p[j].t;
        if dt > 1e-12 {
            (p[j + 1].v - p[j].v) / dt
        } else {
            0.0
        }
    };
    i >= 1 && i + 1 < p.len() && (a(i) - a(i - 1)).abs() > 1e-6
}

/// Resamples a densely timed path into `out.points` every `spacing` metres of travel (larger
/// when the path would not fit into [`MAX_PATH_POINTS`]), keeping the first and last samples and
/// every stop (change of direction). Headings are wrapped to (−π, π].
pub fn write_timed(p: &[TimedSample], spacing: f64, out: &mut PathMsg) {
    out.count = 0;
    if p.is_empty() {
        return;
    }
    let total = path_length(p);
    let stops = p
        .windows(2)
        .filter(|w| w[0].v * w[1].v < 0.0 || (w[1].v == 0.0 && w[0].v != 0.0))
        .count();
    let switches = (1..p.len())
        .filter(|&i| p[i].kappa != p[i - 1].kappa || (i + 1 < p.len() && accel_change(p, i)))
        .count();
    let use_switches =
        2 + 2 * stops + switches + (total / spacing).ceil() as usize <= MAX_PATH_POINTS;
    let room = MAX_PATH_POINTS
        .saturating_sub(2 + 2 * stops + if use_switches { switches } else { 0 })
        .max(2);
    let spacing = spacing.max(total / room as f64);
    let mut n = 0usize;
    let mut push = |s: &TimedSample, n: &mut usize| {
        if *n < MAX_PATH_POINTS {
            out.points[*n] = PathPoint {
                t: s.t,
                x: s.x,
                y: s.y,
                heading: wrap_angle(s.psi),
                speed: s.v,
                curvature: s.kappa,
            };
            *n += 1;
        }
    };
    push(&p[0], &mut n);
    let mut since = 0.0;
    for i in 1..p.len() {
        let d = (p[i].x - p[i - 1].x).hypot(p[i].y - p[i - 1].y);
        since += d;
        let last = i + 1 == p.len();
        let stop = !last && (p[i].v == 0.0 || p[i].v * p[i + 1].v < 0.0);
        // A point wherever the curvature input switches, so that between two consecutive points
        // the curvature is constant and the speed linear in time (exact re-simulation).
        let switch = p[i].kappa != p[i - 1].kappa || (!last && accel_change(p, i));
        if since >= spacing - 1e-9 || last || stop || (use_switches && switch && since > 1e-6) {
            push(&p[i], &mut n);
            since = 0.0;
        }
    }
    out.count = n as u32;
}
