//! Radar detections from the ego frame to the global frame (4.1.2, first sentence: "the
//! estimated position and heading of the own vehicle are used to place the obstacles on a
//! global map"), with their covariance and the static-object range-rate test.
//!
//! The radar reports, per object, the range `r` to its nearest point, the bearing `φ` relative
//! to the heading, the range rate and the radius `R`. For a circle the nearest point lies on the
//! line from the sensor to the centre, so with the radar at `p_r = p + m u(ψ)` (`m` the mounting
//! distance ahead of the rear axle, `u(a) = (cos a, sin a)`) the centre is
//! `c = p_r + (r + R) u(ψ + φ)`. Its covariance is `J_pose P_pose J_poseᵀ + J_meas R_meas J_measᵀ`.
//!
//! A static object seen from the moving radar has range rate
//! `ṙ_static = −u(ψ+φ)·v_r = −(v cos φ + ω m sin φ)`, `v_r` the radar's velocity; a detection
//! whose measured range rate differs from it by more than a threshold is moving.

use config::sensors::RadarParams;
use config::SensorParams;
use ipc_types::RadarDetection;
use nalgebra::{Matrix2, Matrix3, Vector2};

/// Ego pose (and its uncertainty) at a radar scan's timestamp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EgoAtScan {
    /// X [m].
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Heading [rad].
    pub psi: f64,
    /// Speed [m/s].
    pub v: f64,
    /// Yaw rate [rad/s].
    pub w: f64,
    /// Covariance of (X, Y, ψ).
    pub cov: Matrix3<f64>,
    /// Variance of the speed.
    pub speed_var: f64,
}

/// The radar's geometry and noise (2.2.2, `config/defaults/sensors.toml`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadarModel {
    /// Mounting distance ahead of the rear axle [m].
    pub mount_x_m: f64,
    /// Boresight relative to the heading [rad] (0 front, π rear).
    pub mount_yaw_rad: f64,
    /// Largest range [m].
    pub range_m: f64,
    /// Full field of view [rad].
    pub fov_rad: f64,
    /// Range σ² [m²].
    pub range_var: f64,
    /// Bearing σ² [rad²].
    pub bearing_var: f64,
    /// Range-rate σ² [(m/s)²].
    pub range_rate_var: f64,
    /// Radius σ² [m²].
    pub radius_var: f64,
}

impl RadarModel {
    /// The front radar of the sensor parameters (σ floored so covariances stay invertible).
    pub fn from_sensors(s: &SensorParams) -> Self {
        Self::from_params(&s.radar)
    }

    /// One radar's model (σ floored so covariances stay invertible).
    pub fn from_params(r: &RadarParams) -> Self {
        Self {
            mount_x_m: r.mount_x_m,
            mount_yaw_rad: r.mount_yaw_rad,
            range_m: r.range_m,
            fov_rad: r.fov_rad,
            range_var: r.range_std_m.max(1e-3).powi(2),
            bearing_var: r.bearing_std_rad.max(1e-4).powi(2),
            range_rate_var: r.range_rate_std_mps.max(1e-3).powi(2),
            radius_var: r.radius_std_m.max(1e-3).powi(2),
        }
    }

    /// True when the global point `(px, py)` with clearance `radius` lies inside the radar's
    /// range and field of view from `ego` (used to decide whether a missing detection counts).
    pub fn sees(&self, ego: &EgoAtScan, px: f64, py: f64, radius: f64) -> bool {
        self.mount().sees(ego.x, ego.y, ego.psi, px, py, radius)
    }

    /// The mounting geometry.
    pub fn mount(&self) -> ipc_types::geometry::RadarMount {
        ipc_types::geometry::RadarMount {
            mount_x_m: self.mount_x_m,
            mount_yaw_rad: self.mount_yaw_rad,
            range_m: self.range_m,
            half_fov_rad: 0.5 * self.fov_rad,
        }
    }
}

/// One detection in the global frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GlobalDetection {
    /// Scan time [s].
    pub t_s: f64,
    /// Centre X [m].
    pub x: f64,
    /// Centre Y [m].
    pub y: f64,
    /// Covariance of the centre (radar noise plus the ego pose uncertainty).
    pub cov: Matrix2<f64>,
    /// The radar's own part of `cov` (range, radius and bearing noise), plus
    /// [`SENSOR_COV_FLOOR_M2`]. The ego pose error is strongly correlated from scan to scan
    /// (a slowly varying offset), so it biases positions but barely the velocity of a track:
    /// the velocity fit and the track filters weight detections with this part.
    pub cov_sensor: Matrix2<f64>,
    /// Radius [m].
    pub radius: f64,
    /// Measured range rate [m/s].
    pub range_rate: f64,
    /// Variance of a range-rate prediction from a known object velocity (radar noise plus the
    /// ego-speed uncertainty).
    pub range_rate_var: f64,
    /// `measured − static` range rate [m/s].
    pub range_rate_residual: f64,
    /// True when the range rate says the object moves.
    pub moving: bool,
    /// Radar position X [m].
    pub radar_x: f64,
    /// Radar position Y [m].
    pub radar_y: f64,
    /// Radar velocity X [m/s].
    pub radar_vx: f64,
    /// Radar velocity Y [m/s].
    pub radar_vy: f64,
}

impl GlobalDetection {
    /// Predicted range rate of an object at `(px, py)` moving with `(vx, vy)`, and its
    /// gradient with respect to the object position is neglected (it is O(|v_rel| / range)).
    pub fn predicted_range_rate(&self, px: f64, py: f64, vx: f64, vy: f64) -> (f64, f64, f64) {
        let dx = px - self.radar_x;
        let dy = py - self.radar_y;
        let d = (dx * dx + dy * dy).sqrt().max(1e-3);
        let (ux, uy) = (dx / d, dy / d);
        (
            ux * (vx - self.radar_vx) + uy * (vy - self.radar_vy),
            ux,
            uy,
        )
    }
}

impl GlobalDetection {
    /// Gradient of [`GlobalDetection::predicted_range_rate`] with respect to the object
    /// position: `∂(u·v_rel)/∂p = (I − u uᵀ) v_rel / d`, i.e. the line of sight turns by
    /// the cross-range offset over the distance. Of order `|v_rel| / d` (0.1 1/s for 5 m/s at
    /// 50 m), so a cross-range error of the 0.5 m of one bearing σ moves the range rate by half
    /// its σ: a filter that leaves it out reads that as obstacle velocity.
    pub fn range_rate_position_gradient(&self, px: f64, py: f64, vx: f64, vy: f64) -> (f64, f64) {
        let dx = px - self.radar_x;
        let dy = py - self.radar_y;
        let d = (dx * dx + dy * dy).sqrt().max(1e-3);
        let (nx, ny) = (-dy / d, dx / d);
        let vn = nx * (vx - self.radar_vx) + ny * (vy - self.radar_vy);
        (nx * vn / d, ny * vn / d)
    }
}

/// Floor added to [`GlobalDetection::cov_sensor`] per axis [m²] (the uncorrelated part of the
/// ego position error, about 0.1 m).
pub const SENSOR_COV_FLOOR_M2: f64 = 0.01;

/// Converts one detection; `None` when a field is not finite or the geometry is degenerate.
pub fn to_global(
    ego: &EgoAtScan,
    radar: &RadarModel,
    det: &RadarDetection,
    t_s: f64,
    moving_threshold_mps: f64,
) -> Option<GlobalDetection> {
    if !(det.range_m.is_finite()
        && det.bearing_rad.is_finite()
        && det.range_rate_mps.is_finite()
        && det.radius_m.is_finite())
    {
        return None;
    }
    let radius = det.radius_m.max(0.0);
    let (sp, cp) = ego.psi.sin_cos();
    let a = ego.psi + det.bearing_rad;
    let (sa, ca) = a.sin_cos();
    let m = radar.mount_x_m;
    let rr = det.range_m.max(0.0) + radius;
    let radar_x = ego.x + m * cp;
    let radar_y = ego.y + m * sp;
    let x = radar_x + rr * ca;
    let y = radar_y + rr * sa;
    // ∂c/∂(X, Y, ψ).
    let mut jp = nalgebra::Matrix2x3::<f64>::zeros();
    jp[(0, 0)] = 1.0;
    jp[(1, 1)] = 1.0;
    jp[(0, 2)] = -m * sp - rr * sa;
    jp[(1, 2)] = m * cp + rr * ca;
    let u = Vector2::new(ca, sa);
    let ut = Vector2::new(-sa, ca);
    let cov_sensor = (radar.range_var + radar.radius_var) * u * u.transpose()
        + radar.bearing_var * rr * rr * ut * ut.transpose()
        + Matrix2::identity() * SENSOR_COV_FLOOR_M2;
    let cov =
        jp * ego.cov * jp.transpose() + cov_sensor - Matrix2::identity() * SENSOR_COV_FLOOR_M2;
    let radar_vx = ego.v * cp - ego.w * m * sp;
    let radar_vy = ego.v * sp + ego.w * m * cp;
    let rr_static = -(u.x * radar_vx + u.y * radar_vy);
    let residual = det.range_rate_mps - rr_static;
    let range_rate_var = radar.range_rate_var + ego.speed_var;
    let out = GlobalDetection {
        t_s,
        x,
        y,
        cov,
        cov_sensor,
        radius,
        range_rate: det.range_rate_mps,
        range_rate_var,
        range_rate_residual: residual,
        moving: residual.abs() > moving_threshold_mps,
        radar_x,
        radar_y,
        radar_vx,
        radar_vy,
    };
    if out.x.is_finite() && out.y.is_finite() && out.cov.iter().all(|v| v.is_finite()) {
        Some(out)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_placed_along_bearing_from_radar() {
        let ego = EgoAtScan {
            x: 10.0,
            y: 5.0,
            psi: core::f64::consts::FRAC_PI_2,
            v: 4.0,
            w: 0.0,
            cov: Matrix3::zeros(),
            speed_var: 0.0,
        };
        let radar = RadarModel {
            mount_yaw_rad: 0.0,
            mount_x_m: 4.0,
            range_m: 80.0,
            fov_rad: 1.5,
            range_var: 0.04,
            bearing_var: 1e-4,
            range_rate_var: 0.01,
            radius_var: 0.01,
        };
        // Object straight ahead, nearest point 20 m from the radar, radius 2 m: centre at
        // (10, 5 + 4 + 22). Static: range rate −v.
        let det = RadarDetection {
            range_m: 20.0,
            bearing_rad: 0.0,
            range_rate_mps: -4.0,
            radius_m: 2.0,
        };
        let g = to_global(&ego, &radar, &det, 0.0, 0.6).unwrap();
        assert!((g.x - 10.0).abs() < 1e-9 && (g.y - 31.0).abs() < 1e-9);
        assert!(!g.moving);
        // Range noise is along the bearing (Y here), bearing noise across it (X).
        assert!((g.cov[(1, 1)] - 0.05).abs() < 1e-9);
        assert!((g.cov[(0, 0)] - 1e-4 * 22.0 * 22.0).abs() < 1e-9);
        // An object closing at 3 m/s on top of the ego motion is moving.
        let det2 = RadarDetection {
            range_rate_mps: -7.0,
            ..det
        };
        assert!(to_global(&ego, &radar, &det2, 0.0, 0.6).unwrap().moving);
        let bad = RadarDetection {
            range_m: f64::NAN,
            ..det
        };
        assert!(to_global(&ego, &radar, &bad, 0.0, 0.6).is_none());
    }
}
