//! Ego-vehicle EKF (4.1.1): Algorithm 2 of 3.8 with the prediction model (4.1), extended.
//!
//! # State
//! `x̂ = [X, Y, ψ, v, c, b_g]`: position of the rear-axle reference point, heading, speed,
//! curvature and gyro bias. (4.1) holds ψ constant and takes v as an input; here
//! - `v` is a state (random walk) so the wheel-speed samples are *measurements* with their own
//!   noise and outlier gate instead of an unfiltered input;
//! - `c` is a state (random walk, the curvature of the truck model of 2.3) driving
//!   `ψ̇ = v c`, so the heading is propagated between the 10 Hz GPS headings by the 100 Hz
//!   gyro. Curvature rather than a free yaw rate encodes the non-holonomic constraint: a truck
//!   standing still cannot yaw. So at standstill the gyro (`y = v c + b_g`) measures its own
//!   bias directly and the heading does not drift, which matters at the start of a run, where
//!   a free yaw-rate state let GPS-heading noise and an unknown bias wander the heading by
//!   ~0.01 rad (0.5 m of map error at 50 m of radar range). `c` is also what the low-level
//!   MPC's model (4.3.1) needs;
//! - `b_g` is the gyro bias (random walk), observable from standstill and from the GPS
//!   heading, so a MEMS bias does not become a heading drift during a GPS dropout.
//!
//! β of (4.1) is 0: the reference point is the rear axle, whose velocity is along the heading.

//! # Prediction (time update, Algorithm 2 lines 12–13)
//! At each sample's timestamp (IMU and wheel rate), with `h = t − t_prev` split into steps of
//! at most [`MAX_PREDICT_STEP_S`]: `X += h v cos(ψ + v c h/2)`, `Y += h v sin(ψ + v c h/2)`,
//! `ψ += h v c`; `v, c, b_g` constant. `P = F P Fᵀ + Q h` with `Q` from the configured PSDs.
//!
//! # Measurement update (lines 6–11), in Joseph form
//! - GPS (lat/lon converted to the local frame, heading): `y = [X, Y, ψ]`, heading innovation
//!   wrapped to (−π, π];
//! - wheel speed: `y = v`; IMU yaw rate: `y = v c + b_g`.
//!
//! Every update is gated: the squared Mahalanobis distance `εᵀ S⁻¹ ε` must stay under the
//! configured χ² quantile, otherwise the sample is rejected and counted. The gate widens by
//! itself as `P` grows (S contains P), so after a GPS dropout the first fix is accepted. When
//! `gps_reinit_after` fixes in a row are rejected (the estimate, not GPS, is wrong), position and
//! heading are re-initialised from GPS. Non-finite inputs never reach the filter, and an update
//! whose result is not finite is undone.
//!
//! # Memory
//! No allocation after construction: the state lives in nalgebra `SMatrix` values.

use ipc_types::geometry::wrap_angle;
use ipc_types::{EgoEstimate, Pose};
use nalgebra::{SMatrix, SVector};

use config::estimator::{EkfInit, EkfParams};
use config::SensorParams;

/// State dimension.
pub const NX: usize = 6;
/// Index of X in the state.
pub const IX: usize = 0;
/// Index of Y.
pub const IY: usize = 1;
/// Index of ψ.
pub const IPSI: usize = 2;
/// Index of v.
pub const IV: usize = 3;
/// Index of the curvature c.
pub const IC: usize = 4;
/// Index of the gyro bias.
pub const IB: usize = 5;

/// Longest single prediction step [s]; longer gaps are split.
pub const MAX_PREDICT_STEP_S: f64 = 0.02;
/// Most prediction sub-steps in one call; a longer gap uses longer steps (bounded work after
/// a long sensor outage).
pub const MAX_PREDICT_STEPS: u32 = 100;
/// Largest curvature σ (the covariance of c is clamped there while standing) [1/m].
pub const MAX_CURVATURE_STD_1PM: f64 = 0.3;

/// Covariance of (X, Y, ψ).
pub type PoseCovariance = SMatrix<f64, 3, 3>;

type Vx = SVector<f64, NX>;
type Mx = SMatrix<f64, NX, NX>;

/// Why [`EgoEkf::new`] refused its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EkfInitError {
    /// A noise value or σ is negative, zero where it must be positive, or not finite.
    BadNoise,
    /// The start pose is not finite.
    BadStart,
}

/// Result of one measurement update.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpdateOutcome {
    /// The measurement was fused.
    Accepted,
    /// The innovation gate rejected it.
    Gated,
    /// The filter re-initialised from this measurement.
    Reinitialised,
    /// The filter is not initialised yet and the measurement could not initialise it.
    NotInitialised,
    /// The update produced a non-finite result and was undone.
    Numerical,
}

/// Counters of the ego EKF (since construction).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EkfCounters {
    /// GPS fixes fused.
    pub gps_accepted: u32,
    /// GPS fixes rejected by the gate.
    pub gps_rejected: u32,
    /// Re-initialisations from GPS.
    pub gps_reinits: u32,
    /// Wheel-speed samples rejected by the gate.
    pub speed_rejected: u32,
    /// IMU yaw-rate samples rejected by the gate.
    pub yaw_rate_rejected: u32,
    /// Samples whose timestamp lay before the filter time (fused without prediction).
    pub out_of_order: u32,
    /// Updates undone because their result was not finite.
    pub numerical: u32,
}

/// Filter constants derived once from [`EkfParams`] and [`SensorParams`].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tuning {
    q: [f64; NX],
    r_gps: [f64; 3],
    r_speed: f64,
    r_yaw: f64,
    p0: [f64; NX],
    gps_gate: f64,
    speed_gate: f64,
    yaw_gate: f64,
    gps_reinit_after: u32,
    rate_reinit_after: u32,
    max_pos_var: f64,
    init: EkfInit,
}

/// The ego EKF.
#[derive(Debug, Clone)]
pub struct EgoEkf {
    x: Vx,
    p: Mx,
    t_ns: u64,
    initialised: bool,
    tun: Tuning,
    gps_reject_run: u32,
    speed_reject_run: u32,
    yaw_reject_run: u32,
    last_gps_accept_ns: Option<u64>,
    counters: EkfCounters,
}

fn ok_pos(v: f64) -> bool {
    v.is_finite() && v > 0.0
}
fn ok_nonneg(v: f64) -> bool {
    v.is_finite() && v >= 0.0
}

impl EgoEkf {
    /// A filter tuned by `p` and the sensor noise of `s`. With [`EkfInit::StartPose`] it starts
    /// at `start` at time 0; with [`EkfInit::FirstGps`] it waits for the first GPS fix.
    ///
    /// # Memory allocation
    /// None (the filter is a plain value).
    pub fn new(p: &EkfParams, s: &SensorParams, start: &Pose) -> Result<Self, EkfInitError> {
        let pos = [
            p.init_position_std_m,
            p.init_heading_std_rad,
            p.init_speed_std_mps,
            p.init_curvature_std_1pm,
            p.init_gyro_bias_std_radps,
            p.speed_psd,
            p.curvature_psd,
            p.gps_gate_chi2,
            p.speed_gate_chi2,
            p.yaw_rate_gate_chi2,
            p.max_position_std_m,
        ];
        let nonneg = [
            p.position_psd,
            p.heading_psd,
            p.gyro_bias_psd,
            s.gps.position_std_m,
            s.gps.heading_std_rad,
            s.wheel_speed.std_mps,
            s.imu.yaw_rate_std_radps,
        ];
        if !pos.iter().all(|&v| ok_pos(v)) || !nonneg.iter().all(|&v| ok_nonneg(v)) {
            return Err(EkfInitError::BadNoise);
        }
        if !(start.x.is_finite()
            && start.y.is_finite()
            && start.heading.is_finite()
            && start.speed.is_finite())
        {
            return Err(EkfInitError::BadStart);
        }
        // A measurement σ of exactly 0 would make S singular with a converged P; floor it.
        let floor = |v: f64, f: f64| (v * v).max(f * f);
        let tun = Tuning {
            q: [
                p.position_psd,
                p.position_psd,
                p.heading_psd,
                p.speed_psd,
                p.curvature_psd,
                p.gyro_bias_psd,
            ],
            r_gps: [
                floor(s.gps.position_std_m, 1e-3),
                floor(s.gps.position_std_m, 1e-3),
                floor(s.gps.heading_std_rad, 1e-4),
            ],
            r_speed: floor(s.wheel_speed.std_mps, 1e-4),
            r_yaw: floor(s.imu.yaw_rate_std_radps, 1e-5),
            p0: [
                p.init_position_std_m.powi(2),
                p.init_position_std_m.powi(2),
                p.init_heading_std_rad.powi(2),
                p.init_speed_std_mps.powi(2),
                p.init_curvature_std_1pm.powi(2),
                p.init_gyro_bias_std_radps.powi(2),
            ],
            gps_gate: p.gps_gate_chi2,
            speed_gate: p.speed_gate_chi2,
            yaw_gate: p.yaw_rate_gate_chi2,
            gps_reinit_after: p.gps_reinit_after.max(1),
            rate_reinit_after: p.rate_reinit_after.max(1),
            max_pos_var: p.max_position_std_m.powi(2),
            init: p.init,
        };
        let mut ekf = Self {
            x: Vx::zeros(),
            p: Mx::from_diagonal(&Vx::from(tun.p0)),
            t_ns: 0,
            initialised: false,
            tun,
            gps_reject_run: 0,
            speed_reject_run: 0,
            yaw_reject_run: 0,
            last_gps_accept_ns: None,
            counters: EkfCounters::default(),
        };
        if p.init == EkfInit::StartPose {
            ekf.x[IX] = start.x;
            ekf.x[IY] = start.y;
            ekf.x[IPSI] = wrap_angle(start.heading);
            ekf.x[IV] = start.speed;
            ekf.initialised = true;
        }
        Ok(ekf)
    }

    /// True once the filter has a state (always with [`EkfInit::StartPose`]).
    pub fn is_initialised(&self) -> bool {
        self.initialised
    }

    /// Time of the current state [ns].
    pub fn time_ns(&self) -> u64 {
        self.t_ns
    }

    /// The state vector `[X, Y, ψ, v, c, b_g]`.
    pub fn state(&self) -> [f64; NX] {
        let mut s = [0.0; NX];
        s.copy_from_slice(self.x.as_slice());
        s
    }

    /// The covariance of (X, Y, ψ), row-major.
    pub fn pose_covariance(&self) -> PoseCovariance {
        self.p.fixed_view::<3, 3>(0, 0).into_owned()
    }

    /// Variance of v.
    pub fn speed_variance(&self) -> f64 {
        self.p[(IV, IV)]
    }

    /// Counters since construction.
    pub fn counters(&self) -> EkfCounters {
        self.counters
    }

    /// Time of the last accepted GPS fix [ns], if any.
    pub fn last_gps_accept_ns(&self) -> Option<u64> {
        self.last_gps_accept_ns
    }

    /// Time update (Algorithm 2, lines 12–13) from the filter time to `t_ns`. A `t_ns` in the
    /// past does nothing (and is counted by the callers that then update).
    pub fn predict_to(&mut self, t_ns: u64) {
        if !self.initialised {
            self.t_ns = self.t_ns.max(t_ns);
            return;
        }
        if t_ns <= self.t_ns {
            return;
        }
        let total = (t_ns - self.t_ns) as f64 * 1e-9;
        let mut n = (total / MAX_PREDICT_STEP_S).ceil() as u32;
        n = n.clamp(1, MAX_PREDICT_STEPS);
        let h = total / n as f64;
        for _ in 0..n {
            self.predict_step(h);
        }
        self.t_ns = t_ns;
    }

    fn predict_step(&mut self, h: f64) {
        let x = self.x;
        let v = x[IV];
        let k = x[IC];
        let psi_m = x[IPSI] + 0.5 * h * v * k;
        let (s, c) = psi_m.sin_cos();
        self.x[IX] += h * v * c;
        self.x[IY] += h * v * s;
        self.x[IPSI] = wrap_angle(x[IPSI] + h * v * k);
        // F = ∂f/∂x at x̂ (first-order Taylor expansion, 3.9).
        let mut f = Mx::identity();
        f[(IX, IPSI)] = -h * v * s;
        f[(IX, IV)] = h * c - 0.5 * h * h * v * k * s;
        f[(IX, IC)] = -0.5 * h * h * v * v * s;
        f[(IY, IPSI)] = h * v * c;
        f[(IY, IV)] = h * s + 0.5 * h * h * v * k * c;
        f[(IY, IC)] = 0.5 * h * h * v * v * c;
        f[(IPSI, IV)] = h * k;
        f[(IPSI, IC)] = h * v;
        let mut p = f * self.p * f.transpose();
        for i in 0..NX {
            p[(i, i)] += self.tun.q[i] * h;
        }
        self.p = p;
        self.clamp_covariance();
    }

    /// Keeps a long dropout from growing P without bound: scales rows/columns of X, Y, ψ back
    /// (a congruence, so P stays positive semi-definite).
    fn clamp_covariance(&mut self) {
        let limits = [
            (IX, self.tun.max_pos_var),
            (IY, self.tun.max_pos_var),
            (IPSI, core::f64::consts::PI * core::f64::consts::PI),
            (IC, MAX_CURVATURE_STD_1PM * MAX_CURVATURE_STD_1PM),
        ];
        for (i, lim) in limits {
            let v = self.p[(i, i)];
            if v > lim {
                let k = (lim / v).sqrt();
                for j in 0..NX {
                    self.p[(i, j)] *= k;
                    self.p[(j, i)] *= k;
                }
            }
        }
    }

    /// Generic gated update (Algorithm 2, lines 7–11), Joseph form. `gate <= 0` disables the gate.
    fn update<const M: usize>(
        &mut self,
        innov: SVector<f64, M>,
        h: SMatrix<f64, M, NX>,
        r: SMatrix<f64, M, M>,
        gate: f64,
    ) -> UpdateOutcome {
        let ph = self.p * h.transpose();
        let s = h * ph + r;
        let Some(s_inv) = s.try_inverse() else {
            self.counters.numerical += 1;
            return UpdateOutcome::Numerical;
        };
        let d2 = (innov.transpose() * s_inv * innov)[(0, 0)];
        if !d2.is_finite() {
            self.counters.numerical += 1;
            return UpdateOutcome::Numerical;
        }
        if gate > 0.0 && d2 > gate {
            return UpdateOutcome::Gated;
        }
        let k = ph * s_inv;
        let x_new = self.x + k * innov;
        let ikh = Mx::identity() - k * h;
        let mut p_new = ikh * self.p * ikh.transpose() + k * r * k.transpose();
        p_new = 0.5 * (p_new + p_new.transpose());
        if x_new.iter().all(|v| v.is_finite()) && p_new.iter().all(|v| v.is_finite()) {
            self.x = x_new;
            self.x[IPSI] = wrap_angle(self.x[IPSI]);
            self.p = p_new;
            UpdateOutcome::Accepted
        } else {
            self.counters.numerical += 1;
            UpdateOutcome::Numerical
        }
    }

    fn advance(&mut self, t_ns: u64) {
        if t_ns < self.t_ns && self.initialised {
            self.counters.out_of_order += 1;
        }
        self.predict_to(t_ns);
    }

    /// GPS update at `t_ns` with a position `(x, y)` already in the local frame and a heading
    /// `psi`. All inputs must be finite (the caller filters them).
    pub fn update_gps(&mut self, t_ns: u64, x: f64, y: f64, psi: f64) -> UpdateOutcome {
        if !self.initialised {
            if self.tun.init == EkfInit::FirstGps {
                self.t_ns = self.t_ns.max(t_ns);
                self.reinit_pose(x, y, psi);
                self.initialised = true;
                self.last_gps_accept_ns = Some(t_ns);
                self.counters.gps_accepted += 1;
                return UpdateOutcome::Reinitialised;
            }
            return UpdateOutcome::NotInitialised;
        }
        self.advance(t_ns);
        let innov = SVector::<f64, 3>::new(
            x - self.x[IX],
            y - self.x[IY],
            wrap_angle(psi - self.x[IPSI]),
        );
        let mut h = SMatrix::<f64, 3, NX>::zeros();
        h[(0, IX)] = 1.0;
        h[(1, IY)] = 1.0;
        h[(2, IPSI)] = 1.0;
        let r = SMatrix::<f64, 3, 3>::from_diagonal(&SVector::<f64, 3>::from(self.tun.r_gps));
        match self.update(innov, h, r, self.tun.gps_gate) {
            UpdateOutcome::Accepted => {
                self.gps_reject_run = 0;
                self.counters.gps_accepted += 1;
                self.last_gps_accept_ns = Some(t_ns);
                UpdateOutcome::Accepted
            }
            UpdateOutcome::Gated => {
                self.counters.gps_rejected += 1;
                self.gps_reject_run += 1;
                if self.gps_reject_run >= self.tun.gps_reinit_after {
                    self.reinit_pose(x, y, psi);
                    self.gps_reject_run = 0;
                    self.counters.gps_reinits += 1;
                    self.last_gps_accept_ns = Some(t_ns);
                    UpdateOutcome::Reinitialised
                } else {
                    UpdateOutcome::Gated
                }
            }
            other => other,
        }
    }

    /// Sets X, Y, ψ to a GPS fix with the GPS covariance, decoupled from v, ω, b_g.
    fn reinit_pose(&mut self, x: f64, y: f64, psi: f64) {
        self.x[IX] = x;
        self.x[IY] = y;
        self.x[IPSI] = wrap_angle(psi);
        for i in 0..3 {
            for j in 0..NX {
                self.p[(i, j)] = 0.0;
                self.p[(j, i)] = 0.0;
            }
            self.p[(i, i)] = self.tun.r_gps[i];
        }
    }

    /// Wheel-speed update at `t_ns` (finite input).
    pub fn update_speed(&mut self, t_ns: u64, v: f64) -> UpdateOutcome {
        if !self.initialised {
            // Before the first fix only the speed is known; keep it for the initial state.
            self.x[IV] = v;
            return UpdateOutcome::NotInitialised;
        }
        self.advance(t_ns);
        let mut h = SMatrix::<f64, 1, NX>::zeros();
        h[(0, IV)] = 1.0;
        let gate = if self.speed_reject_run >= self.tun.rate_reinit_after {
            0.0
        } else {
            self.tun.speed_gate
        };
        let out = self.update(
            SVector::<f64, 1>::new(v - self.x[IV]),
            h,
            SMatrix::<f64, 1, 1>::new(self.tun.r_speed),
            gate,
        );
        match out {
            UpdateOutcome::Gated => {
                self.speed_reject_run += 1;
                self.counters.speed_rejected += 1;
            }
            UpdateOutcome::Accepted => self.speed_reject_run = 0,
            _ => {}
        }
        out
    }

    /// IMU yaw-rate update at `t_ns` (finite input): `y = v c + b_g`.
    pub fn update_yaw_rate(&mut self, t_ns: u64, w: f64) -> UpdateOutcome {
        if !self.initialised {
            return UpdateOutcome::NotInitialised;
        }
        self.advance(t_ns);
        let mut h = SMatrix::<f64, 1, NX>::zeros();
        h[(0, IV)] = self.x[IC];
        h[(0, IC)] = self.x[IV];
        h[(0, IB)] = 1.0;
        let gate = if self.yaw_reject_run >= self.tun.rate_reinit_after {
            0.0
        } else {
            self.tun.yaw_gate
        };
        let out = self.update(
            SVector::<f64, 1>::new(w - self.x[IV] * self.x[IC] - self.x[IB]),
            h,
            SMatrix::<f64, 1, 1>::new(self.tun.r_yaw),
            gate,
        );
        match out {
            UpdateOutcome::Gated => {
                self.yaw_reject_run += 1;
                self.counters.yaw_rate_rejected += 1;
            }
            UpdateOutcome::Accepted => self.yaw_reject_run = 0,
            _ => {}
        }
        out
    }

    /// The estimate at the filter time (Algorithm 2, line 14) as an [`EgoEstimate`].
    pub fn estimate(&self) -> EgoEstimate {
        let v = self.x[IV];
        let k = self.x[IC];
        let (pxx, pyy, pxy) = (self.p[(IX, IX)], self.p[(IY, IY)], self.p[(IX, IY)]);
        let tr = 0.5 * (pxx + pyy);
        let det = pxx * pyy - pxy * pxy;
        let lmax = tr + (tr * tr - det).max(0.0).sqrt();
        EgoEstimate {
            pose: Pose {
                x: self.x[IX],
                y: self.x[IY],
                heading: self.x[IPSI],
                speed: v,
            },
            curvature: k,
            yaw_rate: v * k,
            position_std_m: lmax.max(0.0).sqrt(),
            heading_std_rad: self.p[(IPSI, IPSI)].max(0.0).sqrt(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> (EkfParams, SensorParams) {
        let d = crate::estimator::tests_support::defaults();
        (d.controller.estimator.ekf.clone(), d.sensors.clone())
    }

    #[test]
    fn straight_line_prediction_matches_closed_form() {
        let (p, s) = params();
        let start = Pose {
            x: 1.0,
            y: 2.0,
            heading: 0.3,
            speed: 5.0,
        };
        let mut ekf = EgoEkf::new(&p, &s, &start).unwrap();
        ekf.predict_to(2_000_000_000);
        let st = ekf.state();
        assert!((st[IX] - (1.0 + 10.0 * 0.3f64.cos())).abs() < 1e-9);
        assert!((st[IY] - (2.0 + 10.0 * 0.3f64.sin())).abs() < 1e-9);
        // Covariance grows and stays symmetric.
        let pc = ekf.pose_covariance();
        assert!(pc[(0, 0)] > p.init_position_std_m.powi(2));
        assert!((pc[(0, 1)] - pc[(1, 0)]).abs() < 1e-12);
    }

    #[test]
    fn circle_prediction_with_yaw_rate() {
        let (p, s) = params();
        let mut ekf = EgoEkf::new(&p, &s, &Pose::default()).unwrap();
        ekf.x[IV] = 2.0;
        ekf.x[IC] = 0.1; // radius 10 m, yaw rate 0.2 rad/s
        ekf.predict_to((core::f64::consts::PI / 0.2 * 1e9) as u64); // half a circle
        let st = ekf.state();
        assert!(st[IX].abs() < 1e-3, "{st:?}");
        assert!((st[IY] - 20.0).abs() < 1e-3, "{st:?}");
    }

    #[test]
    fn gps_outlier_is_gated_and_reinit_after_run() {
        let (p, s) = params();
        let mut ekf = EgoEkf::new(&p, &s, &Pose::default()).unwrap();
        for k in 1..=50u64 {
            assert_eq!(
                ekf.update_gps(k * 100_000_000, 0.0, 0.0, 0.0),
                UpdateOutcome::Accepted
            );
        }
        assert_eq!(
            ekf.update_gps(5_100_000_000, 20.0, 0.0, 0.0),
            UpdateOutcome::Gated
        );
        assert!(ekf.state()[IX].abs() < 1e-9);
        let mut last = UpdateOutcome::Gated;
        for k in 0..(p.gps_reinit_after - 1) as u64 {
            last = ekf.update_gps(5_200_000_000 + k * 100_000_000, 20.0, 0.0, 0.0);
        }
        assert_eq!(last, UpdateOutcome::Reinitialised);
        assert!((ekf.state()[IX] - 20.0).abs() < 1e-9);
        assert_eq!(ekf.counters().gps_rejected, p.gps_reinit_after);
    }
}
