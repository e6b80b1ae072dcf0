//! From the search's geometric path to a timed, kinematically feasible trajectory: dense
//! sampling of the constant-curvature segments, a speed profile (accelerate, cruise, brake;
//! stop at every change of direction; lateral-acceleration limit `v² |κ| ≤ a_lat`), and its
//! sampling at `N + 1` equally spaced times as the warm start of the optimal control problem.
//!
//! The timed path is also the planner's fallback: it is collision-free (the search checked it on
//! the inflated map) and kinematically feasible, so it can be published when the optimiser runs
//! out of time.

use super::model::{Input, State};
use super::search::{arc, Segment};

/// A timed sample of a path.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TimedSample {
    /// Time from the start [s].
    pub t: f64,
    /// X [m].
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Heading [rad], unwrapped.
    pub psi: f64,
    /// Signed speed [m/s].
    pub v: f64,
    /// Curvature of the piece that starts here [1/m].
    pub kappa: f64,
}

/// Limits of the speed profile.
#[derive(Debug, Clone, Copy)]
pub struct ProfileLimits {
    /// Forward speed limit [m/s].
    pub v_forward: f64,
    /// Reverse speed limit (magnitude) [m/s].
    pub v_reverse: f64,
    /// Acceleration [m/s²].
    pub accel: f64,
    /// Deceleration (magnitude) [m/s²].
    pub decel: f64,
    /// Lateral acceleration [m/s²].
    pub lateral: f64,
}

/// The discretised trajectory of the optimal control problem: `N + 1` nodes, `N` inputs held
/// over intervals of `h` seconds (final time `T = N h`).
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// States `[x, y, ψ, v]` at `t = k h`.
    pub nodes: Vec<State>,
    /// Inputs `[a, δ]` over `[k h, (k + 1) h)`.
    pub inputs: Vec<Input>,
    /// Interval length [s].
    pub h: f64,
}

impl Trajectory {
    /// Intervals N.
    pub fn intervals(&self) -> usize {
        self.inputs.len()
    }
    /// Final time T [s].
    pub fn duration(&self) -> f64 {
        self.h * self.inputs.len() as f64
    }
}

/// Samples `segs` from `start` at most `ds` apart: `(x, y, ψ, κ, dir)` where κ and dir describe
/// the piece from this sample to the next; the last sample ends the path.
pub fn densify(
    start: (f64, f64, f64),
    segs: &[Segment],
    ds: f64,
) -> Vec<(f64, f64, f64, f64, f64, f64)> {
    let mut out = Vec::new();
    let mut p = start;
    for q in segs {
        if q.length <= 1e-9 {
            continue;
        }
        let n = ((q.length / ds).ceil() as usize).max(1);
        let piece = q.length / n as f64;
        for i in 0..n {
            let r = arc(p.0, p.1, p.2, q.kappa, q.dir * piece * i as f64);
            out.push((r.0, r.1, r.2, q.kappa, q.dir, piece));
        }
        p = arc(p.0, p.1, p.2, q.kappa, q.dir * q.length);
    }
    let last_dir = out.last().map_or(1.0, |s| s.4);
    out.push((p.0, p.1, p.2, 0.0, last_dir, 0.0));
    out
}

/// Speed profile over the dense samples of [`densify`]: starts at `v0`, ends at `v_end`, stops
/// at each change of direction, and respects `lim`.
pub fn speed_profile(
    dense: &[(f64, f64, f64, f64, f64, f64)],
    v0: f64,
    v_end: f64,
    lim: &ProfileLimits,
) -> Vec<TimedSample> {
    let m = dense.len();
    let mut w = vec![0.0f64; m];
    for i in 0..m {
        let dir = dense[i].4;
        let mut cap = if dir > 0.0 {
            lim.v_forward
        } else {
            lim.v_reverse
        };
        for j in [i.saturating_sub(1), i] {
            if j + 1 < m {
                let k = dense[j].3.abs();
                if k > 1e-9 {
                    cap = cap.min((lim.lateral / k).sqrt());
                }
                let vd = if dense[j].4 > 0.0 {
                    lim.v_forward
                } else {
                    lim.v_reverse
                };
                cap = cap.min(vd);
            }
        }
        if i > 0 && i + 1 < m && dense[i].4 != dense[i - 1].4 {
            cap = 0.0;
        }
        w[i] = cap;
    }
    w[0] = if v0 * dense[0].4 > 0.0 {
        v0.abs().min(w[0].max(v0.abs()))
    } else {
        0.0
    };
    w[m - 1] = v_end.abs().min(w[m - 1].max(v_end.abs()));
    for i in 0..m - 1 {
        let ds = dense[i].5;
        w[i + 1] = w[i + 1].min((w[i] * w[i] + 2.0 * lim.accel * ds).sqrt());
    }
    for i in (0..m - 1).rev() {
        let ds = dense[i].5;
        let cap = (w[i + 1] * w[i + 1] + 2.0 * lim.decel * ds).sqrt();
        if i > 0 {
            w[i] = w[i].min(cap);
        }
    }
    let mut out = Vec::with_capacity(m);
    let mut t = 0.0;
    for i in 0..m {
        let d = &dense[i];
        let dir = if i + 1 < m {
            d.4
        } else {
            dense[i.saturating_sub(1)].4
        };
        out.push(TimedSample {
            t,
            x: d.0,
            y: d.1,
            psi: d.2,
            v: dir * w[i],
            kappa: d.3,
        });
        if i + 1 < m {
            let s = w[i] + w[i + 1];
            t += if s > 1e-9 { 2.0 * d.5 / s } else { 0.0 };
        }
    }
    // At a change of direction the speed is zero; its sign is the next piece's.
    out
}

/// State of the timed path at time `t`, with the piece's constant acceleration.
pub fn timed_state(p: &[TimedSample], t: f64) -> State {
    let t = t.clamp(0.0, p.last().map_or(0.0, |s| s.t));
    let i = match p.binary_search_by(|s| s.t.total_cmp(&t)) {
        Ok(i) => i,
        Err(i) => i.saturating_sub(1),
    }
    .min(p.len().saturating_sub(2));
    if p.len() < 2 {
        let s = p[0];
        return [s.x, s.y, s.psi, s.v];
    }
    let a = p[i];
    let b = p[i + 1];
    let dt = b.t - a.t;
    let tau = t - a.t;
    let (w0, w1) = (a.v.abs(), b.v.abs());
    let dir = if a.v != 0.0 {
        a.v.signum()
    } else if b.v != 0.0 {
        b.v.signum()
    } else {
        1.0
    };
    let acc = if dt > 1e-12 { (w1 - w0) / dt } else { 0.0 };
    let sigma = w0 * tau + 0.5 * acc * tau * tau;
    let r = arc(a.x, a.y, a.psi, a.kappa, dir * sigma);
    [r.0, r.1, r.2, dir * (w0 + acc * tau)]
}

/// Curvature of the piece of the timed path at time `t`.
pub fn kappa_at(p: &[TimedSample], t: f64) -> f64 {
    match p.binary_search_by(|s| s.t.total_cmp(&t)) {
        Ok(i) => p[i].kappa,
        Err(i) => p[i.saturating_sub(1).min(p.len() - 1)].kappa,
    }
}

/// Samples the timed path at `n + 1` equally spaced times: nodes and the inputs between them.
pub fn to_trajectory(p: &[TimedSample], n: usize, l: f64, delta_max: f64) -> Trajectory {
    let tf = p.last().map_or(0.0, |s| s.t).max(1e-3);
    let h = tf / n as f64;
    let nodes: Vec<State> = (0..=n).map(|k| timed_state(p, k as f64 * h)).collect();
    let mut inputs = Vec::with_capacity(n);
    for k in 0..n {
        let (x0, x1) = (nodes[k], nodes[k + 1]);
        let a = (x1[3] - x0[3]) / h;
        let ds = 0.5 * (x0[3] + x1[3]) * h;
        let dpsi = x1[2] - x0[2];
        let kappa = if ds.abs() > 1e-3 {
            dpsi / ds
        } else {
            kappa_at(p, (k as f64 + 0.5) * h)
        };
        inputs.push([a, (l * kappa).atan().clamp(-delta_max, delta_max)]);
    }
    Trajectory { nodes, inputs, h }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_respects_limits_and_stops_at_cusps() {
        let segs = [
            Segment {
                dir: 1.0,
                kappa: 0.0,
                length: 30.0,
            },
            Segment {
                dir: -1.0,
                kappa: 0.1,
                length: 10.0,
            },
        ];
        let d = densify((0.0, 0.0, 0.0), &segs, 0.25);
        let lim = ProfileLimits {
            v_forward: 5.0,
            v_reverse: 2.0,
            accel: 1.0,
            decel: 1.5,
            lateral: 2.0,
        };
        let p = speed_profile(&d, 0.0, 0.0, &lim);
        let cusp = p
            .iter()
            .position(|s| (s.x - 30.0).abs() < 1e-9 && s.y.abs() < 1e-9)
            .unwrap();
        assert_eq!(p[cusp].v, 0.0);
        for w in p.windows(2) {
            let dv = w[1].v.abs() - w[0].v.abs();
            let dt = w[1].t - w[0].t;
            assert!(dt > 0.0);
            assert!(dv / dt <= 1.0 + 1e-9 && dv / dt >= -1.5 - 1e-9);
        }
        assert!(p.iter().all(|s| s.v <= 5.0 + 1e-12 && s.v >= -2.0 - 1e-12));
        assert_eq!(p.last().unwrap().v, 0.0);
        // Free fall check of time: 30 m from rest to rest with a = 1, b = 1.5, vmax 5 m/s.
        // accel 12.5 m, brake 8.33 m, cruise 9.17 m: t = 5 + 3.33 + 1.83 = 10.17 s.
        assert!((p[cusp].t - 10.1667).abs() < 0.05, "{}", p[cusp].t);
    }
}
