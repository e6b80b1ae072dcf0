//! State and map estimator set-up (4.1, 3.7, 3.8): ego EKF, map generation and moving-obstacle
//! tracking. Defaults in the `[estimator]` section of `config/defaults/controller.toml`; the sensor noise
//! itself comes from `config/defaults/sensors.toml` (the estimator reads both).

use crate::validate::Issues;
use serde::Deserialize;

/// Where the ego EKF takes its first state from (Algorithm 2, line 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EkfInit {
    /// The scenario's start pose (known at start), with the initial σ of [`EkfParams`].
    StartPose,
    /// The first valid GPS fix (position and heading); speed from the first wheel sample.
    FirstGps,
}

/// Ego EKF (4.1.1, Algorithm 2).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EkfParams {
    /// Initialisation source.
    pub init: EkfInit,
    /// Initial position σ per axis [m].
    pub init_position_std_m: f64,
    /// Initial heading σ [rad].
    pub init_heading_std_rad: f64,
    /// Initial speed σ [m/s].
    pub init_speed_std_mps: f64,
    /// Initial curvature σ [1/m].
    pub init_curvature_std_1pm: f64,
    /// Initial gyro-bias σ [rad/s].
    pub init_gyro_bias_std_radps: f64,
    /// Process noise on x and y (model error of (4.1): slip, reference-point offset) [m²/s].
    pub position_psd: f64,
    /// Process noise on ψ [rad²/s].
    pub heading_psd: f64,
    /// Speed random walk [(m/s²)² s].
    pub speed_psd: f64,
    /// Curvature random walk [(1/(m s))² s].
    pub curvature_psd: f64,
    /// Gyro-bias random walk [(rad/s)²/s].
    pub gyro_bias_psd: f64,
    /// χ² gate of a GPS fix (3 degrees of freedom: x, y, ψ).
    pub gps_gate_chi2: f64,
    /// χ² gate of a wheel-speed sample (1 degree of freedom).
    pub speed_gate_chi2: f64,
    /// χ² gate of an IMU yaw-rate sample (1 degree of freedom).
    pub yaw_rate_gate_chi2: f64,
    /// Consecutive gated-out GPS fixes after which the filter re-initialises its position and
    /// heading from GPS (recovery when the estimate, not the fix, is wrong).
    pub gps_reinit_after: u32,
    /// Consecutive gated-out wheel / yaw-rate samples after which the next one is accepted
    /// ungated (recovery after a manoeuvre the random walk did not cover).
    pub rate_reinit_after: u32,
    /// Largest position σ the covariance may reach [m] (it is clamped there during a long
    /// dropout so it stays finite).
    pub max_position_std_m: f64,
}

/// Map generation (4.1.2).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapParams {
    /// Detections a candidate needs before it enters the map.
    pub confirm_hits: u32,
    /// Time a candidate must have been observed before it enters the map [s].
    pub confirm_min_age_s: f64,
    /// A candidate not seen for this long is dropped [s].
    pub candidate_timeout_s: f64,
    /// Mahalanobis χ² gate (2 degrees of freedom) of a detection against a mapped obstacle.
    pub gate_chi2: f64,
    /// Largest centre distance of an association whatever the covariance says [m].
    pub gate_max_m: f64,
    /// Distance gate of a detection against a candidate's last position [m].
    pub candidate_gate_m: f64,
    /// Largest radius difference of an association [m].
    pub radius_gate_m: f64,
    /// A mapped obstacle whose refined centre moved more than this is republished (version
    /// bump) [m].
    pub version_move_m: f64,
    /// A mapped obstacle whose refined radius changed more than this is republished [m].
    pub version_radius_m: f64,
    /// A candidate whose fitted speed is above this is not static [m/s].
    pub static_speed_max_mps: f64,
    /// A detection whose range rate differs from a static object's by more than this is moving
    /// [m/s].
    pub range_rate_moving_mps: f64,
    /// Moving range-rate votes that make a candidate moving.
    pub moving_votes: u32,
    /// A static-looking candidate the truck would reach within `urgent_time_s` (centre distance
    /// under speed × this) enters the map after `urgent_confirm_hits` detections, without the
    /// usual hit count and age: an obstacle appearing close ahead must not wait 1.5 s [s]
    /// (0 disables).
    pub urgent_time_s: f64,
    /// Detections an urgent candidate needs.
    pub urgent_confirm_hits: u32,
    /// A moving candidate within the same reach (centre distance under speed ×
    /// `urgent_time_s`) goes to the tracker after this many detections instead of
    /// `tracker.confirm_hits`, and its track is confirmed (published) at once: a mover that
    /// appears beside a driving truck must not wait 0.9 s for the supervisor to see it.
    pub urgent_track_hits: u32,
}

/// Moving-obstacle tracking (3.7).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackerParams {
    /// Candidate detections before a moving candidate becomes a track.
    pub confirm_hits: u32,
    /// A confirmed track this old whose speed is below the map's `static_speed_max_mps` by
    /// three σ is handed back to the map as a static obstacle [s].
    pub standing_to_map_s: f64,
    /// Fitted speed above which a candidate is moving [m/s].
    pub moving_speed_min_mps: f64,
    /// Constant-position model (3.11): position random walk [m²/s].
    pub cp_position_psd: f64,
    /// Constant-speed model (3.12): speed random walk [(m/s²)² s].
    pub cv_accel_psd: f64,
    /// Constant-speed model: heading random walk [rad²/s].
    pub cv_heading_psd: f64,
    /// Coordinated-turn model (3.13): speed random walk [(m/s²)² s].
    pub ct_accel_psd: f64,
    /// Coordinated-turn model: turn-rate random walk [(rad/s²)² s].
    pub ct_turn_psd: f64,
    /// Probability per second that a track keeps its motion model (Markov chain of the bank).
    pub model_stay_prob_per_s: f64,
    /// Mahalanobis χ² gate (2 degrees of freedom) of a detection against a track.
    pub gate_chi2: f64,
    /// A track inside the radar's view that gets no detection for this long is deleted [s].
    pub delete_missed_s: f64,
    /// A track outside the radar's view coasts this long before it is deleted [s].
    pub coast_s: f64,
}

/// The whole estimator.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatorParams {
    /// Ego EKF.
    pub ekf: EkfParams,
    /// Map generation.
    pub map: MapParams,
    /// Tracking.
    pub tracker: TrackerParams,
}

impl EstimatorParams {
    pub(crate) fn validate(&self, iss: &mut Issues, p: &str) {
        let f = |n: &str| format!("{p}.{n}");
        let e = &self.ekf;
        iss.positive(&f("ekf.init_position_std_m"), e.init_position_std_m);
        iss.positive(&f("ekf.init_heading_std_rad"), e.init_heading_std_rad);
        iss.positive(&f("ekf.init_speed_std_mps"), e.init_speed_std_mps);
        iss.positive(&f("ekf.init_curvature_std_1pm"), e.init_curvature_std_1pm);
        iss.positive(
            &f("ekf.init_gyro_bias_std_radps"),
            e.init_gyro_bias_std_radps,
        );
        iss.non_negative(&f("ekf.position_psd"), e.position_psd);
        iss.non_negative(&f("ekf.heading_psd"), e.heading_psd);
        iss.positive(&f("ekf.speed_psd"), e.speed_psd);
        iss.positive(&f("ekf.curvature_psd"), e.curvature_psd);
        iss.non_negative(&f("ekf.gyro_bias_psd"), e.gyro_bias_psd);
        iss.range(&f("ekf.gps_gate_chi2"), e.gps_gate_chi2, 1.0, 1e6);
        iss.range(&f("ekf.speed_gate_chi2"), e.speed_gate_chi2, 1.0, 1e6);
        iss.range(&f("ekf.yaw_rate_gate_chi2"), e.yaw_rate_gate_chi2, 1.0, 1e6);
        iss.int_range(
            &f("ekf.gps_reinit_after"),
            e.gps_reinit_after as u64,
            1,
            1000,
        );
        iss.int_range(
            &f("ekf.rate_reinit_after"),
            e.rate_reinit_after as u64,
            1,
            10000,
        );
        iss.range(&f("ekf.max_position_std_m"), e.max_position_std_m, 1.0, 1e6);
        let m = &self.map;
        iss.int_range(&f("map.confirm_hits"), m.confirm_hits as u64, 1, 1000);
        iss.non_negative(&f("map.confirm_min_age_s"), m.confirm_min_age_s);
        iss.positive(&f("map.candidate_timeout_s"), m.candidate_timeout_s);
        iss.range(&f("map.gate_chi2"), m.gate_chi2, 1.0, 1e6);
        iss.positive(&f("map.gate_max_m"), m.gate_max_m);
        iss.positive(&f("map.candidate_gate_m"), m.candidate_gate_m);
        iss.positive(&f("map.radius_gate_m"), m.radius_gate_m);
        iss.positive(&f("map.version_move_m"), m.version_move_m);
        iss.positive(&f("map.version_radius_m"), m.version_radius_m);
        iss.positive(&f("map.static_speed_max_mps"), m.static_speed_max_mps);
        iss.positive(&f("map.range_rate_moving_mps"), m.range_rate_moving_mps);
        iss.int_range(&f("map.moving_votes"), m.moving_votes as u64, 1, 1000);
        iss.range(&f("map.urgent_time_s"), m.urgent_time_s, 0.0, 60.0);
        iss.int_range(
            &f("map.urgent_confirm_hits"),
            m.urgent_confirm_hits as u64,
            2,
            1000,
        );
        iss.int_range(
            &f("map.urgent_track_hits"),
            m.urgent_track_hits as u64,
            2,
            1000,
        );
        let t = &self.tracker;
        iss.int_range(&f("tracker.confirm_hits"), t.confirm_hits as u64, 2, 1000);
        iss.positive(&f("tracker.standing_to_map_s"), t.standing_to_map_s);
        iss.positive(&f("tracker.moving_speed_min_mps"), t.moving_speed_min_mps);
        iss.positive(&f("tracker.cp_position_psd"), t.cp_position_psd);
        iss.positive(&f("tracker.cv_accel_psd"), t.cv_accel_psd);
        iss.non_negative(&f("tracker.cv_heading_psd"), t.cv_heading_psd);
        iss.positive(&f("tracker.ct_accel_psd"), t.ct_accel_psd);
        iss.positive(&f("tracker.ct_turn_psd"), t.ct_turn_psd);
        iss.range(
            &f("tracker.model_stay_prob_per_s"),
            t.model_stay_prob_per_s,
            0.0,
            1.0,
        );
        iss.range(&f("tracker.gate_chi2"), t.gate_chi2, 1.0, 1e6);
        iss.positive(&f("tracker.delete_missed_s"), t.delete_missed_s);
        iss.positive(&f("tracker.coast_s"), t.coast_s);
    }
}

#[cfg(test)]
mod tests {
    const BASE: &str = r#"
name = "t"
seed = 1
duration_s = 10.0
[map]
x_min = -10.0
x_max = 10.0
y_min = -10.0
y_max = 10.0
[start]
x = 0.0
y = 0.0
heading = 0.0
[goal]
x = 5.0
y = 0.0
heading = 0.0
"#;

    #[test]
    fn defaults_load_and_overrides_are_validated() {
        let d = crate::load_scenario_str(BASE, "t").unwrap();
        let e = &d.params.controller.estimator;
        assert_eq!(e.ekf.init, super::EkfInit::StartPose);
        assert!(e.map.confirm_hits >= 2);
        let over = format!(
            "{BASE}\n[controller.estimator.ekf]\ninit = \"first_gps\"\n[controller.estimator.map]\nconfirm_hits = 12\n"
        );
        let d = crate::load_scenario_str(&over, "t").unwrap();
        assert_eq!(
            d.params.controller.estimator.ekf.init,
            super::EkfInit::FirstGps
        );
        assert_eq!(d.params.controller.estimator.map.confirm_hits, 12);
        let bad = format!("{BASE}\n[controller.estimator.tracker]\ngate_chi2 = -1.0\n");
        let err = crate::load_scenario_str(&bad, "t").unwrap_err();
        assert!(
            err.0
                .iter()
                .any(|e| e.field == "controller.estimator.tracker.gate_chi2"),
            "{err:?}"
        );
        let unknown = format!("{BASE}\n[controller.estimator.map]\nconfirm_hitz = 3\n");
        assert!(crate::load_scenario_str(&unknown, "t").is_err());
    }
}
