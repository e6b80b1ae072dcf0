//! Moving-obstacle tracking with the three motion models of 3.7.
//!
//! Every track runs a bank of three EKFs (Algorithm 2) on the same detections:
//! - constant position (3.11): `[X_o, Y_o]`, `Ẋ_o = Ẏ_o = 0`;
//! - constant speed (3.12): `Ẋ_o = v_o cos ψ_o`, `Ẏ_o = v_o sin ψ_o` with `v_o`, `ψ_o` constant,
//!   kept in Cartesian velocity `[X_o, Y_o, Ẋ_o, Ẏ_o]` (the same motion; `v_o = |(Ẋ_o, Ẏ_o)|`,
//!   `ψ_o = atan2(Ẏ_o, Ẋ_o)`). In these coordinates the model and both measurements (centre and
//!   range rate `u·v`) are linear, so the filter is the recursive form of the weighted least
//!   squares the track starts from and reaches its Cramér–Rao bound; a polar `[v_o, ψ_o]` EKF
//!   started with the heading uncertainty of a young track (0.1–0.2 rad) linearises badly
//!   and was measured 1.4× above the bound in speed;
//! - coordinated turn, polar velocity (3.13): `[X_o, Y_o, v_o, ψ_o, ω]` with `ψ̇_o = ω`.
//!
//! The measurement is the detection's global centre and its range rate,
//! `y = [X_o, Y_o, u·(v_o − v_radar)]` (`u` the line of sight, see [`super::radar`]), so the
//! radial speed is measured directly and the position track is not the only velocity source.
//! Each filter's innovation likelihood `N(ε; 0, S)` updates the model probabilities `μ` of a
//! Markov chain (stay probability `model_stay_prob_per_s` per second), and the model with the
//! largest `μ` is the track's model; its estimate fills [`Track`]. A filter whose probability
//! falls under [`MU_RESEED`] is re-seeded from the most likely one (a cheap stand-in for the
//! mixing step of an IMM), so a model that becomes right later starts from a good state.
//!
//! Track management: a track is born from a moving map candidate ([`CandidateFit`], the
//! tentative detections and their least-squares velocity) as `Tentative`, becomes `Confirmed`
//! after [`CONFIRM_UPDATES`] associated scans, and is deleted after `delete_missed_s` without a
//! detection while the radar should see it, or `coast_s` while it is out of view. Capacity is
//! [`MAX_TRACKS`]; a track that does not fit is counted in `TrackList::overflow`.
//!
//! [`predict_track`] and [`predict_horizon`] predict from the published [`Track`] fields in
//! closed form (CP: still; CV: straight line; CT: circular arc), so the MPC side gets the same
//! prediction from the message as from the filter.

use super::lowest_free_slot;
use super::map::CandidateFit;
use super::radar::{EgoAtScan, GlobalDetection, RadarModel};
use config::estimator::TrackerParams;
use heapless::Vec as HVec;
use ipc_types::geometry::wrap_angle;
use ipc_types::{MotionModel, Track, TrackList, MAX_TRACKS};
use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};

/// Associated scans after which a tentative track is confirmed (published).
pub const CONFIRM_UPDATES: u32 = 3;
/// A model whose probability falls under this is re-seeded from the most likely model.
pub const MU_RESEED: f64 = 1e-3;
/// Smallest model probability (so every model can come back).
pub const MU_FLOOR: f64 = 1e-4;
/// Initial turn-rate σ of the coordinated-turn filter [rad/s].
pub const INIT_TURN_STD_RADPS: f64 = 0.1;
/// Position random walk added to the CV and CT filters [m²/s] (numerical robustness).
const POS_PSD: f64 = 1e-4;
/// A track missed for at least this long may be re-acquired by a new candidate [s].
pub const REACQUIRE_MIN_MISSED_S: f64 = 0.25;
/// Largest distance of a re-acquisition at zero missed time [m].
pub const REACQUIRE_DISTANCE_M: f64 = 3.0;
/// Growth of the re-acquisition distance with the missed time [m/s].
pub const REACQUIRE_SPEED_MPS: f64 = 2.0;
/// Coordinated turn is reported only while its turn rate exceeds this many σ (see
/// `Bank::reported`).
pub const CT_REPORT_SIGMAS: f64 = 3.0;
/// Coordinated turn is also reported, whatever its turn rate's σ, once its probability
/// reaches this (see `Bank::reported`). On the straight movers of the estimator tests it stays
/// under 0.75 (seeds 1..11); on a 2 m/s, 0.15 rad/s circle it passes 0.8 about 1 s before
/// the turn rate is 3σ away from zero.
pub const CT_REPORT_MU: f64 = 0.8;
/// Longest prediction sub-step [s].
const MAX_STEP_S: f64 = 0.05;

/// Index of the constant-position model in `mu`.
pub const M_CP: usize = 0;
/// Index of the constant-speed model.
pub const M_CV: usize = 1;
/// Index of the coordinated-turn model.
pub const M_CT: usize = 2;

/// Lifecycle of a live track (a deleted one leaves the tracker).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackStatus {
    /// Born, not yet published.
    Tentative,
    /// Published.
    Confirmed,
}

#[derive(Debug, Clone, Copy, Default)]
struct Bank {
    cp_x: SVector<f64, 2>,
    cp_p: SMatrix<f64, 2, 2>,
    cv_x: SVector<f64, 4>,
    cv_p: SMatrix<f64, 4, 4>,
    ct_x: SVector<f64, 5>,
    ct_p: SMatrix<f64, 5, 5>,
    mu: [f64; 3],
}

#[derive(Debug, Clone, Copy)]
struct Slot {
    // The slot it would hold in a fixed array of [`MAX_TRACKS`] slots where a new track takes
    // the lowest free one, which is what [`Tracker::slots`] is ordered by (see there).
    slot: usize,
    status: TrackStatus,
    id: u32,
    bank: Bank,
    t_s: f64,
    born_s: f64,
    last_hit_s: f64,
    updates: u32,
    radius: f64,
    radius_n: u32,
    hit_this_scan: bool,
}

/// Tracker counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TrackerCounters {
    /// Tracks born.
    pub born: u32,
    /// Tracks deleted.
    pub deleted: u32,
    /// Tracks that found no free slot.
    pub overflow: u32,
    /// Detections associated with a track.
    pub associated: u32,
    /// Updates rejected as numerically unusable.
    pub numerical: u32,
    /// Tracks re-initialised from a new candidate near them (id kept).
    pub reacquired: u32,
    /// Standing tracks handed back to the map ([`Tracker::take_standing`]).
    pub to_map: u32,
}

/// A track handed back to the map as a static obstacle ([`Tracker::take_standing`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StandingTrack {
    /// Centre X, global [m].
    pub x: f64,
    /// Centre Y, global [m].
    pub y: f64,
    /// Covariance of the centre, global [m²].
    pub cov: Matrix2<f64>,
    /// Radius [m].
    pub radius: f64,
    /// Detections the track took.
    pub updates: u32,
}

/// Why [`Tracker::new`] refused its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackerInitError {
    /// A noise value, gate or time is not a positive finite number.
    BadParams,
}

/// The moving-obstacle tracker.
#[derive(Debug, Clone)]
pub struct Tracker {
    p: TrackerParams,
    /// Live tracks in slot order (`Slot::slot`; a new one takes the lowest free slot). The
    /// order is that of the published [`TrackList`], and is kept as it was when the tracks
    /// lived in a fixed array of slots. An index into it is what [`Tracker::gate`] returns.
    slots: HVec<Slot, MAX_TRACKS>,
    next_id: u32,
    counters: TrackerCounters,
    // Tracker frame → published frame: rotation δψ, translation.
    frame: (f64, f64, f64),
}

fn norm_polar<const N: usize>(x: &mut SVector<f64, N>) {
    // Polar velocity is ambiguous in sign: keep v ≥ 0 by turning the heading.
    if x[2] < 0.0 {
        x[2] = -x[2];
        x[3] += core::f64::consts::PI;
    }
    x[3] = wrap_angle(x[3]);
}

/// `[X, Y, v, ψ]` with covariance → `[X, Y, Ẋ, Ẏ]` (first-order covariance transform).
fn polar_to_cartesian(
    x: &SVector<f64, 4>,
    p: &SMatrix<f64, 4, 4>,
) -> (SVector<f64, 4>, SMatrix<f64, 4, 4>) {
    let (s, c) = x[3].sin_cos();
    let mut j = SMatrix::<f64, 4, 4>::identity();
    j[(2, 2)] = c;
    j[(2, 3)] = -x[2] * s;
    j[(3, 2)] = s;
    j[(3, 3)] = x[2] * c;
    let pc = j * p * j.transpose();
    (
        SVector::<f64, 4>::new(x[0], x[1], x[2] * c, x[2] * s),
        0.5 * (pc + pc.transpose()),
    )
}

/// `[X, Y, Ẋ, Ẏ]` with covariance → `[X, Y, v, ψ]` (first-order; the heading variance is
/// capped at 1 rad² for a speed near zero).
fn cartesian_to_polar(
    x: &SVector<f64, 4>,
    p: &SMatrix<f64, 4, 4>,
) -> (SVector<f64, 4>, SMatrix<f64, 4, 4>) {
    let v = x[2].hypot(x[3]);
    let (c, s) = if v > 1e-6 {
        (x[2] / v, x[3] / v)
    } else {
        (1.0, 0.0)
    };
    let vj = v.max(0.1);
    let mut j = SMatrix::<f64, 4, 4>::identity();
    j[(2, 2)] = c;
    j[(2, 3)] = s;
    j[(3, 2)] = -s / vj;
    j[(3, 3)] = c / vj;
    let mut pp = j * p * j.transpose();
    pp = 0.5 * (pp + pp.transpose());
    pp[(3, 3)] = pp[(3, 3)].min(1.0);
    (SVector::<f64, 4>::new(x[0], x[1], v, s.atan2(c)), pp)
}

/// EKF measurement update with a 3-D measurement; returns the log-likelihood of the innovation.
fn kf_update<const N: usize>(
    x: &mut SVector<f64, N>,
    p: &mut SMatrix<f64, N, N>,
    innov: Vector3<f64>,
    h: SMatrix<f64, 3, N>,
    r: Matrix3<f64>,
) -> Option<f64> {
    let ph = *p * h.transpose();
    let s = h * ph + r;
    let det = s.determinant();
    let si = s.try_inverse()?;
    let d2 = (innov.transpose() * si * innov)[(0, 0)];
    if !(d2.is_finite() && det > 0.0) {
        return None;
    }
    let k = ph * si;
    let xn = *x + k * innov;
    let ikh = SMatrix::<f64, N, N>::identity() - k * h;
    let mut pn = ikh * *p * ikh.transpose() + k * r * k.transpose();
    pn = 0.5 * (pn + pn.transpose());
    if !(xn.iter().all(|v| v.is_finite()) && pn.iter().all(|v| v.is_finite())) {
        return None;
    }
    *x = xn;
    *p = pn;
    Some(-0.5 * (d2 + det.ln() + 3.0 * (2.0 * core::f64::consts::PI).ln()))
}

impl Bank {
    fn from_fit(f: &CandidateFit) -> Self {
        // The fit's heading is that of the middle of its window (about half the window before
        // `t_s`); under a turn `ω` the heading at `t_s` is `ψ + ω τ`.
        let tau = 0.5 * (f.t_s - f.first_t_s).max(0.0);
        if let Some(mut b) = f.ls.and_then(|(x, p)| Self::from_ls(&x, &p)) {
            b.correlate_turn(tau);
            return b;
        }
        let speed = f.speed();
        let heading = f.vy.atan2(f.vx);
        let vel_var = if f.vel_var.is_finite() {
            f.vel_var
        } else {
            4.0
        };
        let head_var = (vel_var / (speed * speed).max(0.25)).min(1.0);
        let mut b = Bank {
            cp_x: Vector2::new(f.x, f.y),
            cp_p: Matrix2::identity() * f.pos_var,
            mu: [0.1, 0.6, 0.3],
            ..Default::default()
        };
        b.cv_x = SVector::<f64, 4>::new(f.x, f.y, f.vx, f.vy);
        b.cv_p = SMatrix::<f64, 4, 4>::from_diagonal(&SVector::<f64, 4>::new(
            f.pos_var, f.pos_var, vel_var, vel_var,
        ));
        b.ct_x = SVector::<f64, 5>::new(f.x, f.y, speed, heading, 0.0);
        b.ct_p = SMatrix::<f64, 5, 5>::from_diagonal(&SVector::<f64, 5>::new(
            f.pos_var,
            f.pos_var,
            vel_var,
            head_var,
            INIT_TURN_STD_RADPS * INIT_TURN_STD_RADPS,
        ));
        norm_polar(&mut b.ct_x);
        b
    }

    /// The bank from the candidate's weighted least-squares fit `[X, Y, Ẋ, Ẏ]` with covariance
    /// `P`: polar velocity `v = |v|`, `ψ = atan2(Ẏ, Ẋ)` and `P_polar = J P Jᵀ` with the
    /// Jacobian `J` of that map, so the filters start with a consistent covariance (position,
    /// speed and heading correlated). `None` for a fit too slow for a heading.
    fn from_ls(x: &SVector<f64, 4>, p: &SMatrix<f64, 4, 4>) -> Option<Self> {
        let v = x[2].hypot(x[3]);
        if v.is_nan() || v <= 0.1 {
            return None;
        }
        let (c, s) = (x[2] / v, x[3] / v);
        let mut j = SMatrix::<f64, 4, 4>::identity();
        j[(2, 2)] = c;
        j[(2, 3)] = s;
        j[(3, 2)] = -s / v;
        j[(3, 3)] = c / v;
        let mut pp = j * p * j.transpose();
        pp = 0.5 * (pp + pp.transpose());
        pp[(3, 3)] = pp[(3, 3)].min(1.0);
        let mut b = Bank {
            cp_x: Vector2::new(x[0], x[1]),
            cp_p: p.fixed_view::<2, 2>(0, 0).into_owned(),
            mu: [0.1, 0.6, 0.3],
            ..Default::default()
        };
        b.cv_x = *x;
        b.cv_p = 0.5 * (p + p.transpose());
        b.ct_x = SVector::<f64, 5>::new(x[0], x[1], v, s.atan2(c), 0.0);
        b.ct_p.fixed_view_mut::<4, 4>(0, 0).copy_from(&pp);
        b.ct_p[(4, 4)] = INIT_TURN_STD_RADPS * INIT_TURN_STD_RADPS;
        Some(b)
    }

    /// The coordinated-turn filter's start covariance for a heading that was fitted `tau`
    /// seconds before the state's time without a turn: heading `ψ + ω τ`, so
    /// `var ψ += τ² σ_ω²` and `cov(ψ, ω) = τ σ_ω²`. Without it the filter starts with an
    /// over-confident heading and has to learn the turn rate against it, which delayed the
    /// recognition of a turn by about 1 s.
    fn correlate_turn(&mut self, tau: f64) {
        if !(tau.is_finite() && tau > 0.0) {
            return;
        }
        let sw2 = self.ct_p[(4, 4)];
        self.ct_p[(3, 3)] += tau * tau * sw2;
        self.ct_p[(3, 4)] += tau * sw2;
        self.ct_p[(4, 3)] += tau * sw2;
    }

    /// Speed of the CV filter, `|(Ẋ, Ẏ)|`.
    fn cv_speed(&self) -> f64 {
        self.cv_x[2].hypot(self.cv_x[3])
    }

    /// Heading of the CV filter, `atan2(Ẏ, Ẋ)`.
    fn cv_heading(&self) -> f64 {
        self.cv_x[3].atan2(self.cv_x[2])
    }

    /// Variance of the CV speed (along the velocity direction).
    fn cv_speed_var(&self) -> f64 {
        let v = self.cv_speed();
        if v < 1e-6 {
            return 0.5 * (self.cv_p[(2, 2)] + self.cv_p[(3, 3)]);
        }
        let e = Vector2::new(self.cv_x[2] / v, self.cv_x[3] / v);
        let pv = self.cv_p.fixed_view::<2, 2>(2, 2).into_owned();
        (e.transpose() * pv * e)[(0, 0)]
    }

    fn best(&self) -> usize {
        let mut b = 0;
        for j in 1..3 {
            if self.mu[j] > self.mu[b] {
                b = j;
            }
        }
        b
    }

    fn predict(&mut self, dt: f64, p: &TrackerParams) {
        if dt <= 0.0 {
            return;
        }
        let n = ((dt / MAX_STEP_S).ceil() as u32).clamp(1, 200);
        let h = dt / n as f64;
        for _ in 0..n {
            // CP (3.11).
            self.cp_p += Matrix2::identity() * (p.cp_position_psd * h);
            // CV (3.12), Cartesian velocity. Process noise: speed random walk
            // (`cv_accel_psd`) along the velocity, heading random walk (`cv_heading_psd`,
            // i.e. `v² cv_heading_psd` of velocity) across it, integrated into position.
            {
                let x = self.cv_x;
                self.cv_x[0] += h * x[2];
                self.cv_x[1] += h * x[3];
                let mut f = SMatrix::<f64, 4, 4>::identity();
                f[(0, 2)] = h;
                f[(1, 3)] = h;
                let v2 = x[2] * x[2] + x[3] * x[3];
                let (ex, ey) = if v2 > 1e-6 {
                    let v = v2.sqrt();
                    (x[2] / v, x[3] / v)
                } else {
                    (1.0, 0.0)
                };
                let ql = p.cv_accel_psd;
                let qn = p.cv_heading_psd * v2;
                let qv = Matrix2::new(
                    ql * ex * ex + qn * ey * ey,
                    (ql - qn) * ex * ey,
                    (ql - qn) * ex * ey,
                    ql * ey * ey + qn * ex * ex,
                );
                let mut q = SMatrix::<f64, 4, 4>::zeros();
                q.fixed_view_mut::<2, 2>(0, 0)
                    .copy_from(&(qv * (h * h * h / 3.0) + Matrix2::identity() * POS_PSD * h));
                q.fixed_view_mut::<2, 2>(0, 2)
                    .copy_from(&(qv * (h * h / 2.0)));
                q.fixed_view_mut::<2, 2>(2, 0)
                    .copy_from(&(qv * (h * h / 2.0)));
                q.fixed_view_mut::<2, 2>(2, 2).copy_from(&(qv * h));
                self.cv_p = f * self.cv_p * f.transpose() + q;
            }
            // CT (3.13), midpoint heading.
            {
                let x = self.ct_x;
                let pm = x[3] + 0.5 * h * x[4];
                let (s, c) = pm.sin_cos();
                self.ct_x[0] += h * x[2] * c;
                self.ct_x[1] += h * x[2] * s;
                self.ct_x[3] = wrap_angle(x[3] + h * x[4]);
                let mut f = SMatrix::<f64, 5, 5>::identity();
                f[(0, 2)] = h * c;
                f[(0, 3)] = -h * x[2] * s;
                f[(0, 4)] = -0.5 * h * h * x[2] * s;
                f[(1, 2)] = h * s;
                f[(1, 3)] = h * x[2] * c;
                f[(1, 4)] = 0.5 * h * h * x[2] * c;
                f[(3, 4)] = h;
                let q =
                    SVector::<f64, 5>::new(POS_PSD, POS_PSD, p.ct_accel_psd, 1e-6, p.ct_turn_psd)
                        * h;
                self.ct_p = f * self.ct_p * f.transpose() + SMatrix::from_diagonal(&q);
            }
        }
        // Markov chain of the models over dt.
        let stay = p.model_stay_prob_per_s.powf(dt).clamp(0.0, 1.0);
        let sw = 0.5 * (1.0 - stay);
        let m = self.mu;
        for j in 0..3 {
            self.mu[j] = stay * m[j] + sw * (m[(j + 1) % 3] + m[(j + 2) % 3]);
        }
    }

    /// Position and position covariance of model `j`.
    fn position(&self, j: usize) -> (Vector2<f64>, Matrix2<f64>) {
        match j {
            M_CP => (self.cp_x, self.cp_p),
            M_CV => (
                Vector2::new(self.cv_x[0], self.cv_x[1]),
                self.cv_p.fixed_view::<2, 2>(0, 0).into_owned(),
            ),
            _ => (
                Vector2::new(self.ct_x[0], self.ct_x[1]),
                self.ct_p.fixed_view::<2, 2>(0, 0).into_owned(),
            ),
        }
    }

    /// Updates every model with `g`; returns false when no model could use it.
    fn update(&mut self, g: &GlobalDetection) -> bool {
        // Radar noise only: the ego pose error is a slowly varying offset common to the
        // detections (see `GlobalDetection::cov_sensor`).
        let mut r = Matrix3::zeros();
        r.fixed_view_mut::<2, 2>(0, 0).copy_from(&g.cov_sensor);
        r[(2, 2)] = g.range_rate_var;
        let mut ll = [f64::NEG_INFINITY; 3];
        // CP: velocity zero.
        {
            let (rr, _, _) = g.predicted_range_rate(self.cp_x[0], self.cp_x[1], 0.0, 0.0);
            let innov = Vector3::new(g.x - self.cp_x[0], g.y - self.cp_x[1], g.range_rate - rr);
            let mut h = SMatrix::<f64, 3, 2>::zeros();
            h[(0, 0)] = 1.0;
            h[(1, 1)] = 1.0;
            if let Some(l) = kf_update(&mut self.cp_x, &mut self.cp_p, innov, h, r) {
                ll[M_CP] = l;
            }
        }
        // CV: linear in the Cartesian velocity.
        {
            let x = self.cv_x;
            let (rr, ux, uy) = g.predicted_range_rate(x[0], x[1], x[2], x[3]);
            let innov = Vector3::new(g.x - x[0], g.y - x[1], g.range_rate - rr);
            let mut h = SMatrix::<f64, 3, 4>::zeros();
            h[(0, 0)] = 1.0;
            h[(1, 1)] = 1.0;
            let (gx, gy) = g.range_rate_position_gradient(x[0], x[1], x[2], x[3]);
            h[(2, 0)] = gx;
            h[(2, 1)] = gy;
            h[(2, 2)] = ux;
            h[(2, 3)] = uy;
            if let Some(l) = kf_update(&mut self.cv_x, &mut self.cv_p, innov, h, r) {
                ll[M_CV] = l;
            }
        }
        // CT.
        {
            let x = self.ct_x;
            let (s, c) = x[3].sin_cos();
            let (rr, ux, uy) = g.predicted_range_rate(x[0], x[1], x[2] * c, x[2] * s);
            let innov = Vector3::new(g.x - x[0], g.y - x[1], g.range_rate - rr);
            let mut h = SMatrix::<f64, 3, 5>::zeros();
            h[(0, 0)] = 1.0;
            h[(1, 1)] = 1.0;
            let (gx, gy) = g.range_rate_position_gradient(x[0], x[1], x[2] * c, x[2] * s);
            h[(2, 0)] = gx;
            h[(2, 1)] = gy;
            h[(2, 2)] = ux * c + uy * s;
            h[(2, 3)] = x[2] * (-ux * s + uy * c);
            if let Some(l) = kf_update(&mut self.ct_x, &mut self.ct_p, innov, h, r) {
                ll[M_CT] = l;
                norm_polar(&mut self.ct_x);
            }
        }
        let lmax = ll.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !lmax.is_finite() {
            return false;
        }
        let mut sum = 0.0;
        for (m, l) in self.mu.iter_mut().zip(ll) {
            *m *= if l.is_finite() { (l - lmax).exp() } else { 0.0 };
            sum += *m;
        }
        if sum > 0.0 && sum.is_finite() {
            for m in &mut self.mu {
                *m /= sum;
            }
        } else {
            self.mu = [1.0 / 3.0; 3];
        }
        self.reseed();
        true
    }

    fn reseed(&mut self) {
        let b = self.best();
        for j in 0..3 {
            if j == b || self.mu[j] >= MU_RESEED {
                continue;
            }
            match (j, b) {
                (M_CP, _) => {
                    let (x, p) = self.position(b);
                    self.cp_x = x;
                    self.cp_p = p;
                }
                (M_CV, M_CT) => {
                    let polar = self.ct_x.fixed_rows::<4>(0).into_owned();
                    let pp = self.ct_p.fixed_view::<4, 4>(0, 0).into_owned();
                    (self.cv_x, self.cv_p) = polar_to_cartesian(&polar, &pp);
                }
                (M_CT, M_CV) => {
                    let (x4, p4) = cartesian_to_polar(&self.cv_x, &self.cv_p);
                    self.ct_x = SVector::<f64, 5>::new(x4[0], x4[1], x4[2], x4[3], 0.0);
                    self.ct_p = SMatrix::zeros();
                    self.ct_p.fixed_view_mut::<4, 4>(0, 0).copy_from(&p4);
                    self.ct_p[(4, 4)] = INIT_TURN_STD_RADPS * INIT_TURN_STD_RADPS;
                }
                (M_CV, _) => {
                    // From CP: the object (nearly) stopped; velocity ~0 with 1 m/s σ.
                    self.cv_x = SVector::<f64, 4>::new(self.cp_x[0], self.cp_x[1], 0.0, 0.0);
                    self.cv_p = SMatrix::zeros();
                    self.cv_p.fixed_view_mut::<2, 2>(0, 0).copy_from(&self.cp_p);
                    self.cv_p[(2, 2)] = 1.0;
                    self.cv_p[(3, 3)] = 1.0;
                }
                _ => {
                    self.ct_x[0] = self.cp_x[0];
                    self.ct_x[1] = self.cp_x[1];
                    self.ct_x[2] = 0.0;
                    self.ct_x[4] = 0.0;
                    self.ct_p = SMatrix::zeros();
                    self.ct_p.fixed_view_mut::<2, 2>(0, 0).copy_from(&self.cp_p);
                    self.ct_p[(2, 2)] = 1.0;
                    self.ct_p[(3, 3)] = 1.0;
                    self.ct_p[(4, 4)] = INIT_TURN_STD_RADPS * INIT_TURN_STD_RADPS;
                }
            }
            self.mu[j] = self.mu[j].max(MU_FLOOR);
        }
        let sum: f64 = self.mu.iter().sum();
        for m in &mut self.mu {
            *m /= sum;
        }
    }

    /// The reported model: the most likely one, except that constant position is not reported
    /// while the moving models still see a clear speed (`v > max(v_min, 3σ_v)`): over a few
    /// scans near the closest point of approach, where the range rate of a crossing object is
    /// small, the (re-seeded) CP filter can win the per-scan likelihood although the object
    /// keeps moving.
    ///
    /// Likewise coordinated turn is reported only while its turn rate is significant
    /// (`|ω| >` [`CT_REPORT_SIGMAS`]` σ_ω`) or its probability has reached [`CT_REPORT_MU`]:
    /// early in a track a CT filter explains the initial heading error of the least-squares
    /// fit by a spurious turn, which bends its 4 s prediction by metres.
    fn reported(&self, v_min: f64) -> usize {
        let b = self.best();
        if b == M_CT {
            let w = self.ct_x[4];
            let sw = self.ct_p[(4, 4)].max(0.0).sqrt();
            if w.abs() <= CT_REPORT_SIGMAS * sw && self.mu[M_CT] < CT_REPORT_MU {
                return M_CV;
            }
            return b;
        }
        if b != M_CP {
            return b;
        }
        let (m, v, var) = if self.mu[M_CT] > self.mu[M_CV] {
            (M_CT, self.ct_x[2], self.ct_p[(2, 2)])
        } else {
            (M_CV, self.cv_speed(), self.cv_speed_var())
        };
        if v > v_min.max(3.0 * var.max(0.0).sqrt()) {
            m
        } else {
            M_CP
        }
    }

    /// The reported estimate as track fields (x, y, heading, speed, turn rate, model).
    fn fields(&self, v_min: f64) -> (f64, f64, f64, f64, f64, MotionModel) {
        match self.reported(v_min) {
            M_CP => (
                self.cp_x[0],
                self.cp_x[1],
                self.cv_heading(),
                0.0,
                0.0,
                MotionModel::ConstantPosition,
            ),
            M_CV => (
                self.cv_x[0],
                self.cv_x[1],
                self.cv_heading(),
                self.cv_speed(),
                0.0,
                MotionModel::ConstantVelocity,
            ),
            _ => (
                self.ct_x[0],
                self.ct_x[1],
                self.ct_x[3],
                self.ct_x[2],
                self.ct_x[4],
                MotionModel::CoordinatedTurn,
            ),
        }
    }
}

impl Tracker {
    /// An empty tracker.
    ///
    /// # Memory allocation
    /// None (a heapless vector of [`MAX_TRACKS`] tracks inside the value).
    pub fn new(p: &TrackerParams) -> Result<Self, TrackerInitError> {
        let pos = [
            p.cp_position_psd,
            p.cv_accel_psd,
            p.ct_accel_psd,
            p.ct_turn_psd,
            p.gate_chi2,
            p.delete_missed_s,
            p.coast_s,
        ];
        let ok = pos.iter().all(|v| v.is_finite() && *v > 0.0)
            && p.cv_heading_psd.is_finite()
            && p.cv_heading_psd >= 0.0
            && (0.0..=1.0).contains(&p.model_stay_prob_per_s);
        if !ok {
            return Err(TrackerInitError::BadParams);
        }
        Ok(Self {
            p: p.clone(),
            slots: HVec::new(),
            next_id: 1,
            counters: TrackerCounters::default(),
            frame: (0.0, 0.0, 0.0),
        })
    }

    /// Counters since construction.
    pub fn counters(&self) -> TrackerCounters {
        self.counters
    }

    /// Live tracks (tentative and confirmed).
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// True when no track is live.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Model probabilities `[CP, CV, CT]` of track `id`.
    pub fn model_probabilities(&self, id: u32) -> Option<[f64; 3]> {
        self.slots.iter().find(|s| s.id == id).map(|s| s.bank.mu)
    }

    /// Turn rate of the coordinated-turn filter of track `id` and its σ (diagnostics).
    pub fn ct_turn_rate(&self, id: u32) -> Option<(f64, f64)> {
        self.slots
            .iter()
            .find(|s| s.id == id)
            .map(|s| (s.bank.ct_x[4], s.bank.ct_p[(4, 4)].max(0.0).sqrt()))
    }

    /// The transform from the frame the detections are given in (the tracker's frame) to the
    /// frame [`Tracker::snapshot`] and [`Tracker::predict`] publish in:
    /// `p = R(dpsi) p_tracker + (tx, ty)`, headings `+ dpsi`. Identity until set.
    pub fn set_frame(&mut self, dpsi: f64, tx: f64, ty: f64) {
        if dpsi.is_finite() && tx.is_finite() && ty.is_finite() {
            self.frame = (dpsi, tx, ty);
        }
    }

    fn to_published(&self, x: f64, y: f64) -> (f64, f64) {
        let (d, tx, ty) = self.frame;
        let (s, c) = d.sin_cos();
        (c * x - s * y + tx, s * x + c * y + ty)
    }

    /// Start of a scan at `t_s`: predicts every track to it.
    pub fn begin_scan(&mut self, t_s: f64) {
        for s in self.slots.iter_mut() {
            s.bank.predict(t_s - s.t_s, &self.p);
            s.t_s = s.t_s.max(t_s);
            s.hit_this_scan = false;
        }
    }

    /// The best track for `g` (not yet updated this scan): `(index, squared Mahalanobis
    /// distance)`, the index for [`Tracker::update`].
    pub fn gate(&self, g: &GlobalDetection) -> Option<(usize, f64)> {
        let mut best: Option<(usize, f64)> = None;
        for (i, s) in self.slots.iter().enumerate() {
            if s.hit_this_scan {
                continue;
            }
            let (x, p) = s
                .bank
                .position(s.bank.reported(self.p.moving_speed_min_mps));
            let Some(si) = (p + g.cov).try_inverse() else {
                continue;
            };
            let d = Vector2::new(g.x - x[0], g.y - x[1]);
            let d2 = (d.transpose() * si * d)[(0, 0)];
            let rad_ok = (g.radius - s.radius).abs() <= 1.0_f64.max(0.5 * s.radius);
            if rad_ok && d2 <= self.p.gate_chi2 && best.is_none_or(|(_, b)| d2 < b) {
                best = Some((i, d2));
            }
        }
        best
    }

    /// Updates track `index` (from [`Tracker::gate`]) with `g`.
    pub fn update(&mut self, index: usize, g: &GlobalDetection) {
        let Some(s) = self.slots.get_mut(index) else {
            return;
        };
        if s.bank.update(g) {
            s.hit_this_scan = true;
            s.last_hit_s = g.t_s;
            s.updates += 1;
            s.radius_n += 1;
            s.radius += (g.radius - s.radius) / s.radius_n as f64;
            if s.status == TrackStatus::Tentative && s.updates >= CONFIRM_UPDATES {
                s.status = TrackStatus::Confirmed;
            }
            self.counters.associated += 1;
        } else {
            self.counters.numerical += 1;
        }
    }

    /// A new tentative track from a moving candidate.
    ///
    /// When a live track that has lost its detections (missed for at least
    /// [`REACQUIRE_MIN_MISSED_S`]) is predicted near the fit, that track is re-initialised from
    /// the fit instead and keeps its id: a filter that diverged (e.g. from a poor initial fit)
    /// lets its detections form a new candidate, which is the same object. Its `age_s` keeps
    /// counting from the object's first detection.
    pub fn spawn(&mut self, f: &CandidateFit) {
        let v_min = self.p.moving_speed_min_mps;
        let mut reacquire: Option<(usize, f64)> = None;
        for (i, s) in self.slots.iter().enumerate() {
            let missed = f.t_s - s.last_hit_s;
            if missed < REACQUIRE_MIN_MISSED_S
                || (f.radius - s.radius).abs() > 1.0_f64.max(0.5 * s.radius)
            {
                continue;
            }
            let (x, _) = s.bank.position(s.bank.reported(v_min));
            let d = (x[0] - f.x).hypot(x[1] - f.y);
            if d <= REACQUIRE_DISTANCE_M + REACQUIRE_SPEED_MPS * missed
                && reacquire.is_none_or(|(_, b)| d < b)
            {
                reacquire = Some((i, d));
            }
        }
        if let Some((i, _)) = reacquire {
            let s = &mut self.slots[i];
            s.bank = Bank::from_fit(f);
            s.t_s = f.t_s;
            // The estimate restarts, the observation of the object does not: `age_s` keeps
            // counting from the object's first detection (the id is the same object).
            s.born_s = s.born_s.min(f.first_t_s);
            s.last_hit_s = f.t_s;
            s.hit_this_scan = true;
            self.counters.reacquired += 1;
            return;
        }
        // The lowest free slot is also the position that keeps the list in slot order.
        let k = lowest_free_slot(&self.slots, |s| s.slot);
        let s = Slot {
            slot: k,
            // An urgent hand-over (a mover close to the driving truck) is published at once.
            status: if f.urgent {
                TrackStatus::Confirmed
            } else {
                TrackStatus::Tentative
            },
            id: self.next_id,
            bank: Bank::from_fit(f),
            t_s: f.t_s,
            // Observation starts at the candidate's first detection, not at the handover.
            born_s: f.first_t_s.min(f.t_s),
            last_hit_s: f.t_s,
            updates: 0,
            radius: f.radius,
            radius_n: f.n.max(1),
            hit_this_scan: true,
        };
        if self.slots.insert(k, s).is_err() {
            self.counters.overflow += 1;
            return;
        }
        self.next_id = self.next_id.wrapping_add(1).max(1);
        self.counters.born += 1;
    }

    /// End of a scan at `t_s`: deletes tracks that were missed too long.
    pub fn end_scan(&mut self, t_s: f64, ego: &EgoAtScan, radar: &RadarModel) {
        self.slots.retain(|s| {
            let missed = t_s - s.last_hit_s;
            let (x, _) = s
                .bank
                .position(s.bank.reported(self.p.moving_speed_min_mps));
            let visible = radar.sees(ego, x[0], x[1], s.radius);
            let limit = if visible || s.status == TrackStatus::Tentative {
                self.p.delete_missed_s
            } else {
                self.p.coast_s
            };
            if missed > limit {
                self.counters.deleted += 1;
                return false;
            }
            true
        });
    }

    /// Removes and returns one confirmed track that has been observed for at least
    /// `min_age_s` and whose constant-speed and coordinated-turn speeds are both below `v_max`
    /// by three standard deviations: a static object that a false motion test of its map
    /// candidate sent here (at long range the candidate's short velocity fit is noisy, and the
    /// test is repeated every scan). The position is the constant-position filter's, in the
    /// published (global) frame, with its covariance. `None` when there is no such track.
    pub fn take_standing(&mut self, t_s: f64, min_age_s: f64, v_max: f64) -> Option<StandingTrack> {
        let i = self.slots.iter().position(|s| {
            if s.status != TrackStatus::Confirmed || t_s - s.born_s < min_age_s {
                return false;
            }
            let b = &s.bank;
            let cv = b.cv_speed() + 3.0 * b.cv_speed_var().max(0.0).sqrt();
            let ct = b.ct_x[2].abs() + 3.0 * b.ct_p[(2, 2)].max(0.0).sqrt();
            cv < v_max && ct < v_max
        })?;
        let s = self.slots.remove(i);
        let (d, _, _) = self.frame;
        let (sd, cd) = d.sin_cos();
        let b = &s.bank;
        let (x, y) = (b.cp_x[0], b.cp_x[1]);
        let rot = Matrix2::new(cd, -sd, sd, cd);
        let cov = rot * b.cp_p * rot.transpose();
        self.counters.to_map += 1;
        let (tx, ty) = (self.frame.1, self.frame.2);
        Some(StandingTrack {
            x: cd * x - sd * y + tx,
            y: sd * x + cd * y + ty,
            cov,
            radius: s.radius,
            updates: s.updates,
        })
    }

    /// Writes the confirmed tracks, predicted to `t_s`, into `out`.
    pub fn snapshot(&self, t_s: f64, out: &mut TrackList) {
        let mut n = 0;
        for s in self.slots.iter() {
            if s.status != TrackStatus::Confirmed {
                continue;
            }
            let (x, y, heading, speed, turn_rate, model) =
                s.bank.fields(self.p.moving_speed_min_mps);
            let mut tr = Track {
                x,
                y,
                heading,
                speed,
                turn_rate,
                radius: s.radius,
                age_s: (t_s - s.born_s).max(0.0),
                id: s.id,
                model,
            };
            let dt = t_s - s.t_s;
            if dt > 0.0 {
                let (px, py) = predict_track(&tr, dt);
                tr.x = px;
                tr.y = py;
                tr.heading = wrap_angle(tr.heading + tr.turn_rate * dt);
            }
            (tr.x, tr.y) = self.to_published(tr.x, tr.y);
            tr.heading = wrap_angle(tr.heading + self.frame.0);
            out.tracks[n] = tr;
            n += 1;
        }
        out.count = n as u32;
        out.overflow = self.counters.overflow;
    }

    /// Predicted position of track `id` at time `t_s + dt_s` (`t_s` is usually the tick time
    /// the published [`TrackList`] refers to), or `None` when there is no such track.
    pub fn predict(&self, id: u32, t_s: f64, dt_s: f64) -> Option<(f64, f64)> {
        let s = self.slots.iter().find(|s| s.id == id)?;
        let (x, y, heading, speed, turn_rate, model) = s.bank.fields(self.p.moving_speed_min_mps);
        let tr = Track {
            x,
            y,
            heading,
            speed,
            turn_rate,
            model,
            ..Default::default()
        };
        let (px, py) = predict_track(&tr, t_s - s.t_s + dt_s);
        Some(self.to_published(px, py))
    }
}

/// Closed-form position of `track` after `dt_s` with its own motion model: (3.11) still,
/// (3.12) straight line, (3.13) circular arc (`v/ω (sin(ψ+ωt) − sin ψ)`, ...).
pub fn predict_track(track: &Track, dt_s: f64) -> (f64, f64) {
    match track.model {
        MotionModel::ConstantPosition => (track.x, track.y),
        _ => {
            let w = if track.model == MotionModel::CoordinatedTurn {
                track.turn_rate
            } else {
                0.0
            };
            let v = track.speed;
            let psi = track.heading;
            if w.abs() < 1e-6 {
                let (s, c) = psi.sin_cos();
                (track.x + v * dt_s * c, track.y + v * dt_s * s)
            } else {
                let p1 = psi + w * dt_s;
                (
                    track.x + v / w * (p1.sin() - psi.sin()),
                    track.y + v / w * (psi.cos() - p1.cos()),
                )
            }
        }
    }
}

/// Fills `out[k]` with the predicted position of `track` at `t0_s + k·dt_s` (k = 0, 1, ...),
/// e.g. over the MPC horizon. Allocation-free.
pub fn predict_horizon(track: &Track, t0_s: f64, dt_s: f64, out: &mut [(f64, f64)]) {
    for (k, o) in out.iter_mut().enumerate() {
        *o = predict_track(track, t0_s + k as f64 * dt_s);
    }
}

#[cfg(test)]
mod tests;
