//! Sensor rates, noise and ranges of section 2.2 (defaults in `config/defaults/sensors.toml`), plus the
//! fault injections the robustness tests use.

use crate::validate::Issues;
use serde::Deserialize;

/// GPS (2.2.1).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpsParams {
    /// Output rate [Hz].
    pub rate_hz: f64,
    /// Position noise σ per axis [m].
    pub position_std_m: f64,
    /// Heading noise σ [rad].
    pub heading_std_rad: f64,
}

/// Wheel-speed sensors (2.2.4).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WheelSpeedParams {
    /// Output rate [Hz].
    pub rate_hz: f64,
    /// Speed noise σ [m/s].
    pub std_mps: f64,
}

/// Inertial measurement unit (2.2.3).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuParams {
    /// Output rate [Hz].
    pub rate_hz: f64,
    /// Yaw-rate noise σ [rad/s].
    pub yaw_rate_std_radps: f64,
    /// Acceleration noise σ [m/s²].
    pub accel_std_mps2: f64,
}

/// Radar (2.2.2). The front radar is the thesis's; the rear radar (same model, facing back) is
/// the project's addition, so that a reversing truck sees what is behind it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RadarParams {
    /// False: this radar produces no scans.
    pub enabled: bool,
    /// Scan rate [Hz].
    pub rate_hz: f64,
    /// Time of the first scan [s], in `[0, 1 / rate_hz)`: radars are not synchronised.
    pub offset_s: f64,
    /// Largest range [m].
    pub range_m: f64,
    /// Full field of view [rad], centred on the heading.
    pub fov_rad: f64,
    /// Mounting position ahead of the rear axle [m] (negative: behind it).
    pub mount_x_m: f64,
    /// Direction the radar faces relative to the vehicle heading [rad] (0 front, π rear).
    pub mount_yaw_rad: f64,
    /// Range noise σ [m].
    pub range_std_m: f64,
    /// Bearing noise σ [rad].
    pub bearing_std_rad: f64,
    /// Range-rate noise σ [m/s].
    pub range_rate_std_mps: f64,
    /// Size (radius) noise σ [m].
    pub radius_std_m: f64,
    /// Objects per scan the radar reports (nearest first); at most the message capacity.
    pub capacity: u32,
}

impl RadarParams {
    fn validate(&self, iss: &mut Issues, p: &str) {
        let f = |n: &str| format!("{p}.{n}");
        iss.range(&f("rate_hz"), self.rate_hz, 0.1, 1000.0);
        iss.range(
            &f("offset_s"),
            self.offset_s,
            0.0,
            1.0 / self.rate_hz.max(0.1),
        );
        iss.range(&f("range_m"), self.range_m, 1.0, 500.0);
        iss.range(
            &f("fov_rad"),
            self.fov_rad,
            0.01,
            2.0 * std::f64::consts::PI,
        );
        iss.finite(&f("mount_x_m"), self.mount_x_m);
        iss.range(
            &f("mount_yaw_rad"),
            self.mount_yaw_rad,
            -2.0 * std::f64::consts::PI,
            2.0 * std::f64::consts::PI,
        );
        iss.non_negative(&f("range_std_m"), self.range_std_m);
        iss.non_negative(&f("bearing_std_rad"), self.bearing_std_rad);
        iss.non_negative(&f("range_rate_std_mps"), self.range_rate_std_mps);
        iss.non_negative(&f("radius_std_m"), self.radius_std_m);
        iss.int_range(
            &f("capacity"),
            self.capacity as u64,
            1,
            ipc_types::MAX_RADAR_DETECTIONS as u64,
        );
    }
}

/// Injected faults (all off by default).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultParams {
    /// Start of a GPS dropout [s]; negative: none.
    pub gps_dropout_start_s: f64,
    /// Length of the GPS dropout [s].
    pub gps_dropout_duration_s: f64,
    /// Time of a single GPS jump [s]; negative: none.
    pub gps_jump_at_s: f64,
    /// Size of the GPS jump [m] (applied to X).
    pub gps_jump_m: f64,
    /// Probability per scan of one clutter detection at a random place in the field of view.
    pub radar_clutter_probability: f64,
    /// Time at which one NaN is injected into every sensor field once [s]; negative: none.
    pub nan_at_s: f64,
}

/// All sensors.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorParams {
    /// GPS.
    pub gps: GpsParams,
    /// Wheel speed.
    pub wheel_speed: WheelSpeedParams,
    /// IMU.
    pub imu: ImuParams,
    /// Front radar.
    pub radar: RadarParams,
    /// Rear radar.
    pub rear_radar: RadarParams,
    /// Left side radar.
    pub left_radar: RadarParams,
    /// Right side radar.
    pub right_radar: RadarParams,
    /// Fault injection.
    pub faults: FaultParams,
}

impl SensorParams {
    /// Every radar, in the order of `SensorFrame::radar_scan`: front, rear, left, right.
    pub fn radars(&self) -> [&RadarParams; 4] {
        [
            &self.radar,
            &self.rear_radar,
            &self.left_radar,
            &self.right_radar,
        ]
    }

    pub(crate) fn validate(&self, iss: &mut Issues, p: &str) {
        let f = |n: &str| format!("{p}.{n}");
        iss.range(&f("gps.rate_hz"), self.gps.rate_hz, 0.1, 1000.0);
        iss.non_negative(&f("gps.position_std_m"), self.gps.position_std_m);
        iss.non_negative(&f("gps.heading_std_rad"), self.gps.heading_std_rad);
        iss.range(
            &f("wheel_speed.rate_hz"),
            self.wheel_speed.rate_hz,
            0.1,
            1000.0,
        );
        iss.non_negative(&f("wheel_speed.std_mps"), self.wheel_speed.std_mps);
        iss.range(&f("imu.rate_hz"), self.imu.rate_hz, 0.1, 1000.0);
        iss.non_negative(&f("imu.yaw_rate_std_radps"), self.imu.yaw_rate_std_radps);
        iss.non_negative(&f("imu.accel_std_mps2"), self.imu.accel_std_mps2);
        self.radar.validate(iss, &f("radar"));
        self.rear_radar.validate(iss, &f("rear_radar"));
        self.left_radar.validate(iss, &f("left_radar"));
        self.right_radar.validate(iss, &f("right_radar"));
        iss.finite(
            &f("faults.gps_dropout_start_s"),
            self.faults.gps_dropout_start_s,
        );
        iss.non_negative(
            &f("faults.gps_dropout_duration_s"),
            self.faults.gps_dropout_duration_s,
        );
        iss.finite(&f("faults.gps_jump_at_s"), self.faults.gps_jump_at_s);
        iss.finite(&f("faults.gps_jump_m"), self.faults.gps_jump_m);
        iss.range(
            &f("faults.radar_clutter_probability"),
            self.faults.radar_clutter_probability,
            0.0,
            1.0,
        );
        iss.finite(&f("faults.nan_at_s"), self.faults.nan_at_s);
    }
}
