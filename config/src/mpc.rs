//! Low-level MPC set-up (section 4.3; defaults in the `[mpc]` table of `config/defaults/controller.toml`).

use crate::validate::Issues;
use serde::Deserialize;

/// Largest prediction horizon the controller's buffers are sized for (steps).
pub const MAX_MPC_HORIZON: usize = 60;

/// Tuning and limits of the low-level MPC (4.3).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcParams {
    /// Prediction horizon N [steps] (3.4).
    pub horizon_steps: usize,
    /// Sample time h of the prediction model [s] (3.10.2); horizon T_p = N h.
    pub sample_time_s: f64,
    /// Move blocking (3.6): block lengths in steps, summing to `horizon_steps`.
    pub blocks: Vec<usize>,
    /// When false every step is its own block (no move blocking; for comparison runs).
    pub move_blocking: bool,
    /// Iteration bound of the QP solver (active-set changes).
    pub max_iterations: usize,
    /// Weight on the lateral deviation from the reference point [1/m²].
    pub w_lateral: f64,
    /// `w_lateral` while a moving obstacle is in the QP (a method is engaged): room to evade.
    pub avoid_w_lateral: f64,
    /// `w_heading` while a moving obstacle is in the QP.
    pub avoid_w_heading: f64,
    /// `w_curvature` while a moving obstacle is in the QP.
    pub avoid_w_curvature: f64,
    /// `w_dcurvature` while a moving obstacle is in the QP.
    pub avoid_w_dcurvature: f64,
    /// The avoid weights also apply when the reference comes this close to a static obstacle's
    /// inflated circle (an obstacle the path does not clear by the MPC's margin plus this) [m].
    pub avoid_buffer_m: f64,
    /// Weight on the longitudinal deviation from the reference point [1/m²].
    pub w_longitudinal: f64,
    /// Weight on the heading error [1/rad²].
    pub w_heading: f64,
    /// Weight on the speed error [s²/m²].
    pub w_speed: f64,
    /// Factor on the tracking weights at the last step (terminal cost).
    pub terminal_factor: f64,
    /// Input effort: vRef away from the path speed [s²/m²].
    pub w_vref: f64,
    /// Input effort: curvature demand away from the path curvature [m²].
    pub w_curvature: f64,
    /// Input effort: brake demand [s⁴/m²].
    pub w_brake: f64,
    /// Input rate: change of vRef between blocks [s²/m²].
    pub w_dvref: f64,
    /// Input rate: change of curvature demand between blocks [m²].
    pub w_dcurvature: f64,
    /// Input rate: change of brake demand between blocks [s⁴/m²].
    pub w_dbrake: f64,
    /// Linear weight of an obstacle slack (exact penalty) [1/m].
    pub slack_linear: f64,
    /// Quadratic weight of an obstacle slack [1/m²].
    pub slack_quadratic: f64,
    /// Linear weight of the state-limit slack.
    pub state_slack_linear: f64,
    /// Quadratic weight of the state-limit slack.
    pub state_slack_quadratic: f64,
    /// Clearance kept between the truck's covering circles and a static obstacle [m].
    pub static_margin_m: f64,
    /// Clearance kept between the truck's covering circles and a moving obstacle [m].
    pub moving_margin_m: f64,
    /// Constraint tightening for moving obstacles: the rows keep `moving_margin_m` plus this, so
    /// that the true clearance keeps `moving_margin_m` despite the track's position error [m].
    pub moving_buffer_m: f64,
    /// Circles covering the footprint along its length (1..=4).
    pub footprint_circles: usize,
    /// An obstacle row enters the QP when the linearisation point is closer than this to it [m].
    pub activation_m: f64,
    /// Static obstacles farther than this from the truck are ignored [m].
    pub obstacle_range_m: f64,
    /// At most this many static obstacles (the nearest) enter the QP.
    pub max_static_obstacles: usize,
    /// Extra distance to the forbidden radius when looking for a conflict (4.3.6) [m].
    pub conflict_buffer_m: f64,
    /// A method stays engaged this long after the last predicted conflict [s].
    pub release_hold_s: f64,
    /// Method 3 needs the truck through the conflict zone this long before the obstacle [s].
    pub pass_ahead_gap_s: f64,
    /// Methods 1 and 3: the plane starts this far ahead of the front bumper [m].
    pub p1_ahead_m: f64,
    /// A cusp (change of direction) counts as reached when the truck stands this close to it;
    /// the MPC then follows the next direction segment [m].
    pub cusp_tolerance_m: f64,
    /// Reference selection (4.3.5): smallest look-ahead along the path [m].
    pub lookahead_min_m: f64,
    /// Reference selection (4.3.5): look-ahead growth with speed [s].
    pub lookahead_gain_s: f64,
    /// Lateral acceleration limit v²·c, a soft state constraint linearised in c [m/s²].
    pub max_lateral_accel_mps2: f64,
    /// Command rate limit of vRef [m/s²].
    pub vref_rate_mps2: f64,
    /// Command rate limit of the brake demand [m/s³].
    pub brake_rate_mps3: f64,
    /// Brake demand of a controlled stop [m/s²].
    pub stop_brake_mps2: f64,
    /// Ticks the shifted previous solution may be used before a controlled stop.
    pub fallback_max_ticks: u32,
    /// Obstacle slack above which the situation counts as infeasible (controlled stop) [m].
    pub infeasible_slack_m: f64,
}

impl MpcParams {
    /// Block lengths in use: `blocks`, or all ones without move blocking.
    pub fn block_count(&self) -> usize {
        if self.move_blocking {
            self.blocks.len()
        } else {
            self.horizon_steps
        }
    }

    pub(crate) fn validate(&self, iss: &mut Issues, p: &str) {
        let f = |n: &str| format!("{p}.{n}");
        iss.int_range(
            &f("horizon_steps"),
            self.horizon_steps as u64,
            2,
            MAX_MPC_HORIZON as u64,
        );
        iss.range(&f("sample_time_s"), self.sample_time_s, 0.005, 1.0);
        let sum: usize = self.blocks.iter().sum();
        if self.blocks.is_empty() || self.blocks.contains(&0) || sum != self.horizon_steps {
            iss.push(
                f("blocks"),
                format!("{:?}", self.blocks),
                format!(
                    "a non-empty list of positive block lengths summing to horizon_steps = {}",
                    self.horizon_steps
                ),
            );
        }
        iss.int_range(&f("max_iterations"), self.max_iterations as u64, 1, 10_000);
        for (n, v) in [
            ("w_lateral", self.w_lateral),
            ("avoid_w_lateral", self.avoid_w_lateral),
            ("avoid_w_heading", self.avoid_w_heading),
            ("avoid_w_dcurvature", self.avoid_w_dcurvature),
            ("avoid_buffer_m", self.avoid_buffer_m),
            ("w_longitudinal", self.w_longitudinal),
            ("w_heading", self.w_heading),
            ("w_speed", self.w_speed),
            ("terminal_factor", self.terminal_factor),
            ("w_dvref", self.w_dvref),
            ("w_dcurvature", self.w_dcurvature),
            ("w_dbrake", self.w_dbrake),
            ("slack_linear", self.slack_linear),
            ("state_slack_linear", self.state_slack_linear),
            ("static_margin_m", self.static_margin_m),
            ("moving_margin_m", self.moving_margin_m),
            ("moving_buffer_m", self.moving_buffer_m),
            ("conflict_buffer_m", self.conflict_buffer_m),
            ("release_hold_s", self.release_hold_s),
            ("pass_ahead_gap_s", self.pass_ahead_gap_s),
            ("p1_ahead_m", self.p1_ahead_m),
            ("lookahead_min_m", self.lookahead_min_m),
            ("lookahead_gain_s", self.lookahead_gain_s),
            ("infeasible_slack_m", self.infeasible_slack_m),
        ] {
            iss.non_negative(&f(n), v);
        }
        // Strictly positive: these keep the QP Hessian positive definite.
        for (n, v) in [
            ("w_vref", self.w_vref),
            ("w_curvature", self.w_curvature),
            ("avoid_w_curvature", self.avoid_w_curvature),
            ("w_brake", self.w_brake),
            ("slack_quadratic", self.slack_quadratic),
            ("state_slack_quadratic", self.state_slack_quadratic),
            ("activation_m", self.activation_m),
            ("obstacle_range_m", self.obstacle_range_m),
            ("vref_rate_mps2", self.vref_rate_mps2),
            ("max_lateral_accel_mps2", self.max_lateral_accel_mps2),
            ("brake_rate_mps3", self.brake_rate_mps3),
            ("stop_brake_mps2", self.stop_brake_mps2),
            ("cusp_tolerance_m", self.cusp_tolerance_m),
        ] {
            iss.positive(&f(n), v);
        }
        iss.int_range(&f("footprint_circles"), self.footprint_circles as u64, 1, 4);
        iss.int_range(
            &f("max_static_obstacles"),
            self.max_static_obstacles as u64,
            0,
            16,
        );
        iss.int_range(
            &f("fallback_max_ticks"),
            self.fallback_max_ticks as u64,
            0,
            1000,
        );
    }
}

#[cfg(test)]
mod tests {
    fn load(extra: &str) -> Result<crate::Loaded, crate::ConfigErrors> {
        let text = format!(
            "name = \"t\"\nseed = 1\nduration_s = 5.0\n[map]\nx_min = 0.0\nx_max = 10.0\n\
             y_min = 0.0\ny_max = 10.0\n[start]\nx = 1.0\ny = 1.0\nheading = 0.0\n[goal]\n\
             x = 9.0\ny = 1.0\nheading = 0.0\n[controller.mpc]\n{extra}"
        );
        crate::load_scenario_str(&text, "t.toml")
    }

    #[test]
    fn defaults_are_valid_and_blocks_must_cover_the_horizon() {
        let l = load("").unwrap();
        let m = &l.params.controller.mpc;
        assert_eq!(m.horizon_steps, 40);
        assert_eq!(m.blocks.iter().sum::<usize>(), 40);
        assert_eq!(m.block_count(), 8);
        let e = load("blocks = [10, 10, 10]").unwrap_err().to_string();
        assert!(e.contains("controller.mpc.blocks"), "{e}");
        let e = load("horizon_steps = 100").unwrap_err().to_string();
        assert!(e.contains("controller.mpc.horizon_steps"), "{e}");
        let e = load("w_brake = 0.0\nfootprint_circles = 9")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("w_brake") && e.contains("footprint_circles"),
            "{e}"
        );
        let l = load("move_blocking = false").unwrap();
        assert_eq!(l.params.controller.mpc.block_count(), 40);
    }
}
