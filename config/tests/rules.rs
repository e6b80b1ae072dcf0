//! Every validation rule of the config crate trips on one bad value (issue 20): a table of
//! cases, each a valid scenario with one value made invalid, and the exact problems it must
//! produce (file, field, value as written, what is allowed). Most cases give exactly one
//! problem; the few whose bad value also breaks a rule that depends on it list both. The
//! cross-field rules (a range bounded by another field, `weight_time + weight_distance > 0`,
//! blocks summing to the horizon, start and goal against the map, the obstacles and the
//! vehicle's speeds) have their own cases with a value that is valid alone.
//!
//! `every_rule_in_the_sources_has_a_case` keeps the table complete: it reads the validation code
//! of `config/src/` and asks, per field, for as many cases with distinct messages as that
//! field has rules there.

use std::collections::{BTreeMap, BTreeSet};

const FILE: &str = "rules.toml";

const BASE: &str = r#"
name = "t"
seed = 1
duration_s = 30.0
[map]
x_min = -10.0
x_max = 100.0
y_min = -20.0
y_max = 20.0
[start]
x = 0.0
y = 0.0
heading = 0.0
[goal]
x = 80.0
y = 0.0
heading = 0.0
"#;

/// One case: the scenario text and the problems `(field, value, allowed)` it must produce.
struct Case {
    text: String,
    want: Vec<(String, String, String)>,
}

/// `assignment` in the override table `[table]`: one problem, `field = value: allowed`.
fn p(table: &str, assignment: &str, field: &str, value: &str, allowed: &str) -> Case {
    s(
        format!("{BASE}\n[{table}]\n{assignment}\n"),
        &[(field, value, allowed)],
    )
}

/// A whole scenario text and its problems.
fn s(text: String, want: &[(&str, &str, &str)]) -> Case {
    Case {
        text,
        want: want
            .iter()
            .map(|(f, v, a)| (f.to_string(), v.to_string(), a.to_string()))
            .collect(),
    }
}

/// BASE with its first `from` replaced by `to`.
fn replace(from: &str, to: &str) -> String {
    assert!(BASE.contains(from), "{from}");
    BASE.replacen(from, to, 1)
}

/// BASE with `extra` appended.
fn with(extra: &str) -> String {
    format!("{BASE}\n{extra}\n")
}

const MOVER: &str = "[[moving_obstacle]]\nx = 50.0\ny = 10.0\nheading = 0.0\nspeed = 2.0\nradius = 1.0\nmodel = \"constant_velocity\"";
const PARKED: &str = "[[static_obstacle]]\nx = 40.0\ny = 10.0\nradius = 1.0";

#[rustfmt::skip]
fn cases() -> Vec<Case> {
    let mover = |line: &str| with(&format!("{MOVER}\n{line}"));
    let mover_set = |from: &str, to: &str| with(&MOVER.replacen(from, to, 1));
    let parked_set = |from: &str, to: &str| with(&PARKED.replacen(from, to, 1));
    let many = (0..65)
        .map(|i| format!("[[static_obstacle]]\nx = {}\ny = 15.0\nradius = 0.5\n", i as f64))
        .collect::<String>();
    let mut v = vec![
        // One range, sign or finiteness rule per parameter, in the order of the sources.
        p("vehicle", "mass_kg = 499.0", "vehicle.mass_kg", "499", "a number from 500 to 100000"),
        p("vehicle", "wheelbase_m = 0.0", "vehicle.wheelbase_m", "0", "a number from 1 to 10"),
        p("vehicle", "length_m = 31.0", "vehicle.length_m", "31", "a number from 1 to 30"),
        p("vehicle", "width_m = -0.5", "vehicle.width_m", "-0.5", "a number from 0.5 to 4"),
        p("vehicle", "front_area_m2 = 0.0", "vehicle.front_area_m2", "0", "a number greater than 0"),
        p("vehicle", "c_w = -1.0", "vehicle.c_w", "-1", "a number of at least 0"),
        p("vehicle", "air_density_kgpm3 = 0.0", "vehicle.air_density_kgpm3", "0", "a number greater than 0"),
        p("vehicle", "c_r1 = -1.0", "vehicle.c_r1", "-1", "a number of at least 0"),
        p("vehicle", "c_r2 = -1.0", "vehicle.c_r2", "-1", "a number of at least 0"),
        p("vehicle", "road_slope_rad = -1.3", "vehicle.road_slope_rad", "-1.3", "a number from -0.3 to 0.3"),
        p("vehicle", "gravity_mps2 = 0.0", "vehicle.gravity_mps2", "0", "a number greater than 0"),
        p("vehicle", "k_p = 0.0", "vehicle.k_p", "0", "a number greater than 0"),
        p("vehicle", "k_i = -1.0", "vehicle.k_i", "-1", "a number of at least 0"),
        p("vehicle", "max_drive_accel_mps2 = 0.0", "vehicle.max_drive_accel_mps2", "0", "a number greater than 0"),
        p("vehicle", "max_engine_brake_mps2 = -1.0", "vehicle.max_engine_brake_mps2", "-1", "a number of at least 0"),
        p("vehicle", "t_b_s = -0.99", "vehicle.t_b_s", "-0.99", "a number from 0.01 to 5"),
        p("vehicle", "t_steer_s = -0.99", "vehicle.t_steer_s", "-0.99", "a number from 0.01 to 5"),
        p("vehicle", "min_speed_mps = -21.0", "vehicle.min_speed_mps", "-21", "a number from -20 to 0"),
        p("vehicle", "max_speed_mps = 51.0", "vehicle.max_speed_mps", "51", "a number from 0.1 to 50"),
        p("vehicle", "max_steer_angle_rad = -0.99", "vehicle.max_steer_angle_rad", "-0.99", "a number from 0.01 to 1.2"),
        p("vehicle", "max_steer_rate_radps = 0.0", "vehicle.max_steer_rate_radps", "0", "a number greater than 0"),
        p("vehicle", "max_curvature_1pm = -0.999", "vehicle.max_curvature_1pm", "-0.999", "a number from 0.001 to 1"),
        p("vehicle", "max_curvature_rate_1pms = 0.0", "vehicle.max_curvature_rate_1pms", "0", "a number greater than 0"),
        p("vehicle", "max_brake_demand_mps2 = 16.0", "vehicle.max_brake_demand_mps2", "16", "a number from 0.1 to 15"),
        p("vehicle", "ecu_stop_decel_mps2 = -0.9", "vehicle.ecu_stop_decel_mps2", "-0.9", "a number from 0.1 to 10"),
        p("sensors.gps", "rate_hz = -0.9", "sensors.gps.rate_hz", "-0.9", "a number from 0.1 to 1000"),
        p("sensors.gps", "position_std_m = -1.0", "sensors.gps.position_std_m", "-1", "a number of at least 0"),
        p("sensors.gps", "heading_std_rad = -1.0", "sensors.gps.heading_std_rad", "-1", "a number of at least 0"),
        p("sensors.wheel_speed", "rate_hz = -0.9", "sensors.wheel_speed.rate_hz", "-0.9", "a number from 0.1 to 1000"),
        p("sensors.wheel_speed", "std_mps = -1.0", "sensors.wheel_speed.std_mps", "-1", "a number of at least 0"),
        p("sensors.imu", "rate_hz = -0.9", "sensors.imu.rate_hz", "-0.9", "a number from 0.1 to 1000"),
        p("sensors.imu", "yaw_rate_std_radps = -1.0", "sensors.imu.yaw_rate_std_radps", "-1", "a number of at least 0"),
        p("sensors.imu", "accel_std_mps2 = -1.0", "sensors.imu.accel_std_mps2", "-1", "a number of at least 0"),
        p("sensors.faults", "gps_dropout_start_s = inf", "sensors.faults.gps_dropout_start_s", "inf", "a finite number"),
        p("sensors.faults", "gps_dropout_duration_s = -1.0", "sensors.faults.gps_dropout_duration_s", "-1", "a number of at least 0"),
        p("sensors.faults", "gps_jump_at_s = inf", "sensors.faults.gps_jump_at_s", "inf", "a finite number"),
        p("sensors.faults", "gps_jump_m = inf", "sensors.faults.gps_jump_m", "inf", "a finite number"),
        p("sensors.faults", "radar_clutter_probability = -1.0", "sensors.faults.radar_clutter_probability", "-1", "a number from 0 to 1"),
        p("sensors.faults", "nan_at_s = inf", "sensors.faults.nan_at_s", "inf", "a finite number"),
        p("controller", "rate_hz = 0.0", "controller.rate_hz", "0", "a number from 1 to 1000"),
        p("controller.goal", "position_m = 0.0", "controller.goal.position_m", "0", "a number greater than 0"),
        p("controller.goal", "heading_rad = 0.0", "controller.goal.heading_rad", "0", "a number greater than 0"),
        p("controller.goal", "speed_mps = 0.0", "controller.goal.speed_mps", "0", "a number greater than 0"),
        p("controller.pure_pursuit", "lookahead_min_m = 0.0", "controller.pure_pursuit.lookahead_min_m", "0", "a number greater than 0"),
        p("controller.pure_pursuit", "lookahead_gain_s = -1.0", "controller.pure_pursuit.lookahead_gain_s", "-1", "a number of at least 0"),
        p("controller.pure_pursuit", "cruise_speed_mps = 0.0", "controller.pure_pursuit.cruise_speed_mps", "0", "a number greater than 0"),
        p("controller.pure_pursuit", "stop_decel_mps2 = 0.0", "controller.pure_pursuit.stop_decel_mps2", "0", "a number greater than 0"),
        p("controller.pure_pursuit", "speed_kp = -1.0", "controller.pure_pursuit.speed_kp", "-1", "a number of at least 0"),
        p("controller.pure_pursuit", "speed_ki = -1.0", "controller.pure_pursuit.speed_ki", "-1", "a number of at least 0"),
        p("controller.realtime", "fifo_priority = 100", "controller.realtime.fifo_priority", "100", "a whole number from 0 to 99"),
        p("controller.replan", "off_path_m = 0.0", "controller.replan.off_path_m", "0", "a number greater than 0"),
        p("controller.replan", "min_interval_s = -1.0", "controller.replan.min_interval_s", "-1", "a number of at least 0"),
        p("controller.replan", "initial_position_std_m = 0.0", "controller.replan.initial_position_std_m", "0", "a number greater than 0"),
        p("controller.replan", "initial_max_wait_s = -1.0", "controller.replan.initial_max_wait_s", "-1", "a number of at least 0"),
        p("controller.replan", "stuck_s = 0.0", "controller.replan.stuck_s", "0", "a number greater than 0"),
        p("controller.replan", "no_path_retries = 101", "controller.replan.no_path_retries", "101", "a whole number from 0 to 100"),
        p("controller.replan", "no_path_retry_s = -1.0", "controller.replan.no_path_retry_s", "-1", "a number from 0 to 600"),
        p("controller.supervisor", "static_margin_m = -1.0", "controller.supervisor.static_margin_m", "-1", "a number from 0 to 2"),
        p("controller.supervisor", "moving_margin_m = -1.0", "controller.supervisor.moving_margin_m", "-1", "a number from 0 to 3"),
        p("controller.supervisor", "comfort_decel_mps2 = -0.5", "controller.supervisor.comfort_decel_mps2", "-0.5", "a number from 0.5 to 10"),
        p("controller.supervisor", "horizon_extra_s = -1.0", "controller.supervisor.horizon_extra_s", "-1", "a number from 0 to 5"),
        p("controller.supervisor", "max_horizon_s = -0.5", "controller.supervisor.max_horizon_s", "-0.5", "a number from 0.5 to 12"),
        p("controller.supervisor", "candidate_min_hits = 0", "controller.supervisor.candidate_min_hits", "0", "a whole number from 1 to 1000"),
        p("controller.supervisor", "evade_speed_mps = -1.0", "controller.supervisor.evade_speed_mps", "-1", "a number from 0 to 3"),
        p("controller.supervisor", "evade_look_s = -0.5", "controller.supervisor.evade_look_s", "-0.5", "a number from 0.5 to 12"),
        p("controller.mpc", "sample_time_s = -0.995", "controller.mpc.sample_time_s", "-0.995", "a number from 0.005 to 1"),
        p("controller.mpc", "max_iterations = 0", "controller.mpc.max_iterations", "0", "a whole number from 1 to 10000"),
        p("controller.mpc", "footprint_circles = 0", "controller.mpc.footprint_circles", "0", "a whole number from 1 to 4"),
        p("controller.mpc", "max_static_obstacles = 17", "controller.mpc.max_static_obstacles", "17", "a whole number from 0 to 16"),
        p("controller.mpc", "fallback_max_ticks = 1001", "controller.mpc.fallback_max_ticks", "1001", "a whole number from 0 to 1000"),
        p("controller.mpc", "w_lateral = -1.0", "controller.mpc.w_lateral", "-1", "a number of at least 0"),
        p("controller.mpc", "avoid_w_lateral = -1.0", "controller.mpc.avoid_w_lateral", "-1", "a number of at least 0"),
        p("controller.mpc", "avoid_w_heading = -1.0", "controller.mpc.avoid_w_heading", "-1", "a number of at least 0"),
        p("controller.mpc", "avoid_w_dcurvature = -1.0", "controller.mpc.avoid_w_dcurvature", "-1", "a number of at least 0"),
        p("controller.mpc", "avoid_buffer_m = -1.0", "controller.mpc.avoid_buffer_m", "-1", "a number of at least 0"),
        p("controller.mpc", "w_longitudinal = -1.0", "controller.mpc.w_longitudinal", "-1", "a number of at least 0"),
        p("controller.mpc", "w_heading = -1.0", "controller.mpc.w_heading", "-1", "a number of at least 0"),
        p("controller.mpc", "w_speed = -1.0", "controller.mpc.w_speed", "-1", "a number of at least 0"),
        p("controller.mpc", "terminal_factor = -1.0", "controller.mpc.terminal_factor", "-1", "a number of at least 0"),
        p("controller.mpc", "w_dvref = -1.0", "controller.mpc.w_dvref", "-1", "a number of at least 0"),
        p("controller.mpc", "w_dcurvature = -1.0", "controller.mpc.w_dcurvature", "-1", "a number of at least 0"),
        p("controller.mpc", "w_dbrake = -1.0", "controller.mpc.w_dbrake", "-1", "a number of at least 0"),
        p("controller.mpc", "slack_linear = -1.0", "controller.mpc.slack_linear", "-1", "a number of at least 0"),
        p("controller.mpc", "state_slack_linear = -1.0", "controller.mpc.state_slack_linear", "-1", "a number of at least 0"),
        p("controller.mpc", "static_margin_m = -1.0", "controller.mpc.static_margin_m", "-1", "a number of at least 0"),
        p("controller.mpc", "moving_margin_m = -1.0", "controller.mpc.moving_margin_m", "-1", "a number of at least 0"),
        p("controller.mpc", "moving_buffer_m = -1.0", "controller.mpc.moving_buffer_m", "-1", "a number of at least 0"),
        p("controller.mpc", "conflict_buffer_m = -1.0", "controller.mpc.conflict_buffer_m", "-1", "a number of at least 0"),
        p("controller.mpc", "release_hold_s = -1.0", "controller.mpc.release_hold_s", "-1", "a number of at least 0"),
        p("controller.mpc", "pass_ahead_gap_s = -1.0", "controller.mpc.pass_ahead_gap_s", "-1", "a number of at least 0"),
        p("controller.mpc", "p1_ahead_m = -1.0", "controller.mpc.p1_ahead_m", "-1", "a number of at least 0"),
        p("controller.mpc", "lookahead_min_m = -1.0", "controller.mpc.lookahead_min_m", "-1", "a number of at least 0"),
        p("controller.mpc", "lookahead_gain_s = -1.0", "controller.mpc.lookahead_gain_s", "-1", "a number of at least 0"),
        p("controller.mpc", "infeasible_slack_m = -1.0", "controller.mpc.infeasible_slack_m", "-1", "a number of at least 0"),
        p("controller.mpc", "w_vref = 0.0", "controller.mpc.w_vref", "0", "a number greater than 0"),
        p("controller.mpc", "w_curvature = 0.0", "controller.mpc.w_curvature", "0", "a number greater than 0"),
        p("controller.mpc", "avoid_w_curvature = 0.0", "controller.mpc.avoid_w_curvature", "0", "a number greater than 0"),
        p("controller.mpc", "w_brake = 0.0", "controller.mpc.w_brake", "0", "a number greater than 0"),
        p("controller.mpc", "slack_quadratic = 0.0", "controller.mpc.slack_quadratic", "0", "a number greater than 0"),
        p("controller.mpc", "state_slack_quadratic = 0.0", "controller.mpc.state_slack_quadratic", "0", "a number greater than 0"),
        p("controller.mpc", "activation_m = 0.0", "controller.mpc.activation_m", "0", "a number greater than 0"),
        p("controller.mpc", "obstacle_range_m = 0.0", "controller.mpc.obstacle_range_m", "0", "a number greater than 0"),
        p("controller.mpc", "vref_rate_mps2 = 0.0", "controller.mpc.vref_rate_mps2", "0", "a number greater than 0"),
        p("controller.mpc", "max_lateral_accel_mps2 = 0.0", "controller.mpc.max_lateral_accel_mps2", "0", "a number greater than 0"),
        p("controller.mpc", "brake_rate_mps3 = 0.0", "controller.mpc.brake_rate_mps3", "0", "a number greater than 0"),
        p("controller.mpc", "stop_brake_mps2 = 0.0", "controller.mpc.stop_brake_mps2", "0", "a number greater than 0"),
        p("controller.mpc", "cusp_tolerance_m = 0.0", "controller.mpc.cusp_tolerance_m", "0", "a number greater than 0"),
        p("controller.estimator.ekf", "init_position_std_m = 0.0", "controller.estimator.ekf.init_position_std_m", "0", "a number greater than 0"),
        p("controller.estimator.ekf", "init_heading_std_rad = 0.0", "controller.estimator.ekf.init_heading_std_rad", "0", "a number greater than 0"),
        p("controller.estimator.ekf", "init_speed_std_mps = 0.0", "controller.estimator.ekf.init_speed_std_mps", "0", "a number greater than 0"),
        p("controller.estimator.ekf", "init_curvature_std_1pm = 0.0", "controller.estimator.ekf.init_curvature_std_1pm", "0", "a number greater than 0"),
        p("controller.estimator.ekf", "init_gyro_bias_std_radps = 0.0", "controller.estimator.ekf.init_gyro_bias_std_radps", "0", "a number greater than 0"),
        p("controller.estimator.ekf", "position_psd = -1.0", "controller.estimator.ekf.position_psd", "-1", "a number of at least 0"),
        p("controller.estimator.ekf", "heading_psd = -1.0", "controller.estimator.ekf.heading_psd", "-1", "a number of at least 0"),
        p("controller.estimator.ekf", "speed_psd = 0.0", "controller.estimator.ekf.speed_psd", "0", "a number greater than 0"),
        p("controller.estimator.ekf", "curvature_psd = 0.0", "controller.estimator.ekf.curvature_psd", "0", "a number greater than 0"),
        p("controller.estimator.ekf", "gyro_bias_psd = -1.0", "controller.estimator.ekf.gyro_bias_psd", "-1", "a number of at least 0"),
        p("controller.estimator.ekf", "gps_gate_chi2 = 0.0", "controller.estimator.ekf.gps_gate_chi2", "0", "a number from 1 to 1000000"),
        p("controller.estimator.ekf", "speed_gate_chi2 = 0.0", "controller.estimator.ekf.speed_gate_chi2", "0", "a number from 1 to 1000000"),
        p("controller.estimator.ekf", "yaw_rate_gate_chi2 = 0.0", "controller.estimator.ekf.yaw_rate_gate_chi2", "0", "a number from 1 to 1000000"),
        p("controller.estimator.ekf", "gps_reinit_after = 0", "controller.estimator.ekf.gps_reinit_after", "0", "a whole number from 1 to 1000"),
        p("controller.estimator.ekf", "rate_reinit_after = 0", "controller.estimator.ekf.rate_reinit_after", "0", "a whole number from 1 to 10000"),
        p("controller.estimator.ekf", "max_position_std_m = 0.0", "controller.estimator.ekf.max_position_std_m", "0", "a number from 1 to 1000000"),
        p("controller.estimator.map", "confirm_hits = 0", "controller.estimator.map.confirm_hits", "0", "a whole number from 1 to 1000"),
        p("controller.estimator.map", "confirm_min_age_s = -1.0", "controller.estimator.map.confirm_min_age_s", "-1", "a number of at least 0"),
        p("controller.estimator.map", "candidate_timeout_s = 0.0", "controller.estimator.map.candidate_timeout_s", "0", "a number greater than 0"),
        p("controller.estimator.map", "gate_chi2 = 0.0", "controller.estimator.map.gate_chi2", "0", "a number from 1 to 1000000"),
        p("controller.estimator.map", "gate_max_m = 0.0", "controller.estimator.map.gate_max_m", "0", "a number greater than 0"),
        p("controller.estimator.map", "candidate_gate_m = 0.0", "controller.estimator.map.candidate_gate_m", "0", "a number greater than 0"),
        p("controller.estimator.map", "radius_gate_m = 0.0", "controller.estimator.map.radius_gate_m", "0", "a number greater than 0"),
        p("controller.estimator.map", "version_move_m = 0.0", "controller.estimator.map.version_move_m", "0", "a number greater than 0"),
        p("controller.estimator.map", "version_radius_m = 0.0", "controller.estimator.map.version_radius_m", "0", "a number greater than 0"),
        p("controller.estimator.map", "static_speed_max_mps = 0.0", "controller.estimator.map.static_speed_max_mps", "0", "a number greater than 0"),
        p("controller.estimator.map", "range_rate_moving_mps = 0.0", "controller.estimator.map.range_rate_moving_mps", "0", "a number greater than 0"),
        p("controller.estimator.map", "moving_votes = 0", "controller.estimator.map.moving_votes", "0", "a whole number from 1 to 1000"),
        p("controller.estimator.map", "urgent_time_s = -1.0", "controller.estimator.map.urgent_time_s", "-1", "a number from 0 to 60"),
        p("controller.estimator.map", "urgent_confirm_hits = 1", "controller.estimator.map.urgent_confirm_hits", "1", "a whole number from 2 to 1000"),
        p("controller.estimator.map", "urgent_track_hits = 1", "controller.estimator.map.urgent_track_hits", "1", "a whole number from 2 to 1000"),
        p("controller.estimator.tracker", "confirm_hits = 1", "controller.estimator.tracker.confirm_hits", "1", "a whole number from 2 to 1000"),
        p("controller.estimator.tracker", "standing_to_map_s = 0.0", "controller.estimator.tracker.standing_to_map_s", "0", "a number greater than 0"),
        p("controller.estimator.tracker", "moving_speed_min_mps = 0.0", "controller.estimator.tracker.moving_speed_min_mps", "0", "a number greater than 0"),
        p("controller.estimator.tracker", "cp_position_psd = 0.0", "controller.estimator.tracker.cp_position_psd", "0", "a number greater than 0"),
        p("controller.estimator.tracker", "cv_accel_psd = 0.0", "controller.estimator.tracker.cv_accel_psd", "0", "a number greater than 0"),
        p("controller.estimator.tracker", "cv_heading_psd = -1.0", "controller.estimator.tracker.cv_heading_psd", "-1", "a number of at least 0"),
        p("controller.estimator.tracker", "ct_accel_psd = 0.0", "controller.estimator.tracker.ct_accel_psd", "0", "a number greater than 0"),
        p("controller.estimator.tracker", "ct_turn_psd = 0.0", "controller.estimator.tracker.ct_turn_psd", "0", "a number greater than 0"),
        p("controller.estimator.tracker", "model_stay_prob_per_s = -1.0", "controller.estimator.tracker.model_stay_prob_per_s", "-1", "a number from 0 to 1"),
        p("controller.estimator.tracker", "gate_chi2 = 0.0", "controller.estimator.tracker.gate_chi2", "0", "a number from 1 to 1000000"),
        p("controller.estimator.tracker", "delete_missed_s = 0.0", "controller.estimator.tracker.delete_missed_s", "0", "a number greater than 0"),
        p("controller.estimator.tracker", "coast_s = 0.0", "controller.estimator.tracker.coast_s", "0", "a number greater than 0"),
        p("planner", "margin_m = -1.0\naccept_clearance_m = 0.0", "planner.margin_m", "-1", "a number of at least 0"),
        p("planner", "cruise_speed_mps = -0.9", "planner.cruise_speed_mps", "-0.9", "a number from 0.1 to 30"),
        p("planner", "planning_latency_s = -1.0", "planner.planning_latency_s", "-1", "a number from 0 to 10"),
        p("planner", "path_spacing_m = -0.95", "planner.path_spacing_m", "-0.95", "a number from 0.05 to 10"),
        p("planner", "weight_time = -0.1", "planner.weight_time", "-0.1", "a number of at least 0"),
        p("planner", "weight_distance = -0.1", "planner.weight_distance", "-0.1", "a number of at least 0"),
        p("planner", "weight_steering = -1.0", "planner.weight_steering", "-1", "a number of at least 0"),
        p("planner", "weight_accel = -1.0", "planner.weight_accel", "-1", "a number of at least 0"),
        p("planner", "weight_steer_rate = -1.0", "planner.weight_steer_rate", "-1", "a number of at least 0"),
        p("planner", "weight_jerk = -1.0", "planner.weight_jerk", "-1", "a number of at least 0"),
        p("planner", "reverse_speed_mps = -0.9", "planner.reverse_speed_mps", "-0.9", "a number from 0.1 to 20"),
        p("planner", "max_accel_mps2 = -0.95", "planner.max_accel_mps2", "-0.95", "a number from 0.05 to 10"),
        p("planner", "max_decel_mps2 = -0.95", "planner.max_decel_mps2", "-0.95", "a number from 0.05 to 10"),
        p("planner", "max_lateral_accel_mps2 = -0.9", "planner.max_lateral_accel_mps2", "-0.9", "a number from 0.1 to 10"),
        p("planner", "time_budget_ms = 0.0", "planner.time_budget_ms", "0", "a number from 1 to 60000"),
        p("planner", "covering_circles = 0", "planner.covering_circles", "0", "a whole number from 1 to 8"),
        p("planner", "grid_resolution_m = -0.9", "planner.grid_resolution_m", "-0.9", "a number from 0.1 to 5"),
        p("planner", "heading_bins = 7", "planner.heading_bins", "7", "a whole number from 8 to 360"),
        p("planner", "primitive_length_m = -0.8", "planner.primitive_length_m", "-0.8", "a number from 0.2 to 20"),
        p("planner", "primitive_curvatures = 17", "planner.primitive_curvatures", "17", "a whole number from 1 to 15"),
        p("planner", "reverse_cost_factor = 0.0", "planner.reverse_cost_factor", "0", "a number from 1 to 100"),
        p("planner", "direction_switch_cost_m = -1.0", "planner.direction_switch_cost_m", "-1", "a number of at least 0"),
        p("planner", "max_expansions = 9", "planner.max_expansions", "9", "a whole number from 10 to 10000000"),
        p("planner", "interval_length_m = -0.8", "planner.interval_length_m", "-0.8", "a number from 0.2 to 20"),
        p("planner", "min_intervals = 3", "planner.min_intervals", "3", "a whole number from 4 to 1000"),
        p("planner", "scp_max_iterations = 1001", "planner.scp_max_iterations", "1001", "a whole number from 0 to 1000"),
        p("planner", "scp_step_tolerance = 0.0", "planner.scp_step_tolerance", "0", "a number from 0.000000001 to 1"),
        p("planner", "trust_region_m = -0.99", "planner.trust_region_m", "-0.99", "a number from 0.01 to 100"),
        p("planner", "penalty_weight = 0.0", "planner.penalty_weight", "0", "a number from 1 to 1000000000"),
        p("planner", "goal_tolerance_m = -0.999", "planner.goal_tolerance_m", "-0.999", "a number from 0.001 to 10"),
        p("planner", "goal_heading_tolerance_rad = -0.999", "planner.goal_heading_tolerance_rad", "-0.999", "a number from 0.001 to 1"),
        p("planner", "dense_check_step_m = -0.99", "planner.dense_check_step_m", "-0.99", "a number from 0.01 to 1"),
        p("planner", "replan_off_path_m = -0.9", "planner.replan_off_path_m", "-0.9", "a number from 0.1 to 50"),
        p("planner", "replan_heading_rad = -0.95", "planner.replan_heading_rad", "-0.95", "a number from 0.05 to 3.2"),
        p("planner", "replan_clearance_m = -1.0", "planner.replan_clearance_m", "-1", "a number from 0 to 10"),
        // Rules whose bounds come from another field: a value valid alone, invalid with the
        // other field set.
        p("vehicle", "length_m = 3.0\nrear_overhang_m = 3.5", "vehicle.rear_overhang_m", "3.5", "a number from 0 to 3"),
        p("vehicle", "max_brake_demand_mps2 = 1.0\necu_stop_brake_mps2 = 1.2", "vehicle.ecu_stop_brake_mps2", "1.2", "a number from 0 to 1"),
        p("controller.supervisor", "comfort_decel_mps2 = 5.0\nemergency_decel_mps2 = 4.0", "controller.supervisor.emergency_decel_mps2", "4", "a number from 5 to 10"),
        p("controller", "rate_hz = 30.0", "controller.rate_hz", "30", "a rate whose period is a whole number of nanoseconds (e.g. 25, 50, 100)"),
        p("controller.mpc", "horizon_steps = 1\nblocks = [1]", "controller.mpc.horizon_steps", "1", "a whole number from 2 to 60"),
        p("controller.mpc", "horizon_steps = 30", "controller.mpc.blocks", "[1, 1, 2, 3, 4, 6, 10, 13]", "a non-empty list of positive block lengths summing to horizon_steps = 30"),
        p("controller.mpc", "blocks = [40, 0]", "controller.mpc.blocks", "[40, 0]", "a non-empty list of positive block lengths summing to horizon_steps = 40"),
        p("planner", "min_intervals = 100", "planner.max_intervals", "70", "a whole number from 100 to 1000"),
        p("planner", "margin_m = 0.2", "planner.accept_clearance_m", "0.5", "a number from 0 to 0.2"),
        p("planner", "weight_time = 0.0\nweight_distance = 0.0", "planner.weight_time", "0", "weight_time + weight_distance > 0 (otherwise the final time is unbounded)"),
        p("planner", "primitive_curvatures = 4", "planner.primitive_curvatures", "4", "an odd number (so that straight driving is a primitive)"),
        s(format!("{}\n[vehicle]\nmax_speed_mps = 2.0\n", replace("heading = 0.0\n[goal]", "heading = 0.0\nspeed = 3.0\n[goal]")), &[("start.speed", "3", "a number from -2.78 to 2")]),
        s(replace("heading = 0.0\n[goal]", "heading = 0.0\nspeed = -3.0\n[goal]"), &[("start.speed", "-3", "a number from -2.78 to 22.22")]),
        s(format!("{}\n[vehicle]\nmin_speed_mps = -1.0\n", replace("x = 80.0\ny = 0.0\nheading = 0.0", "x = 80.0\ny = 0.0\nheading = 0.0\nspeed = -2.0")), &[("goal.speed", "-2", "a number from -1 to 22.22")]),
        // The scenario's own rules.
        s(replace("name = \"t\"", "name = \"a b\""), &[("name", "\"a b\"", "a non-empty name of letters, digits, '_' and '-'")]),
        s(replace("duration_s = 30.0", "duration_s = 0.0"), &[("duration_s", "0", "a number greater than 0")]),
        s(replace("duration_s = 30.0", "duration_s = 86401.0"), &[("duration_s", "86401", "at most 86400 s (24 h of sim time)")]),
        s(replace("x_min = -10.0", "x_min = -inf"), &[("map.x_min", "-inf", "a finite number")]),
        s(replace("x_max = 100.0", "x_max = inf"), &[("map.x_max", "inf", "a finite number")]),
        s(replace("y_min = -20.0", "y_min = -inf"), &[("map.y_min", "-inf", "a finite number")]),
        s(replace("y_max = 20.0", "y_max = inf"), &[("map.y_max", "inf", "a finite number")]),
        s(replace("x_min = -10.0", "x_min = 100.0").replacen("x = 0.0\ny = 0.0\nheading = 0.0\n[goal]\nx = 80.0", "x = 100.0\ny = 0.0\nheading = 0.0\n[goal]\nx = 100.0", 1), &[("map.x_max", "100", "greater than map.x_min (100)")]),
        s(replace("y_min = -20.0", "y_min = 20.0").replacen("y = 0.0\nheading = 0.0\n[goal]\nx = 80.0\ny = 0.0", "y = 20.0\nheading = 0.0\n[goal]\nx = 80.0\ny = 20.0", 1), &[("map.y_max", "20", "greater than map.y_min (20)")]),
        s(replace("y_max = 20.0", "y_max = 20.0\norigin_lat = 90.0"), &[("map.origin_lat", "90", "a number from -89 to 89")]),
        s(replace("y_max = 20.0", "y_max = 20.0\norigin_lon = 181.0"), &[("map.origin_lon", "181", "a number from -180 to 180")]),
        s(replace("x = 0.0\ny = 0.0", "x = inf\ny = 0.0"), &[("start.x", "inf", "a finite number")]),
        s(replace("x = 0.0\ny = 0.0", "x = 0.0\ny = nan"), &[("start.y", "NaN", "a finite number")]),
        s(replace("heading = 0.0\n[goal]", "heading = inf\n[goal]"), &[("start.heading", "inf", "a finite number")]),
        s(replace("x = 0.0\ny = 0.0", "x = -50.0\ny = 0.0"), &[("start", "(-50, 0)", "a position inside the map bounds")]),
        s(replace("x = 80.0\ny = 0.0", "lat = 95.0\nlon = 17.6"), &[("goal.lat", "95", "a number from -90 to 90"), ("goal", "GOAL", "a position inside the map bounds")]),
        s(replace("x = 80.0\ny = 0.0", "lat = 59.1955\nlon = 190.0"), &[("goal.lon", "190", "a number from -180 to 180"), ("goal", "GOAL", "a position inside the map bounds")]),
        s(replace("x = 80.0\ny = 0.0", "x = 80.0\ny = 0.0\nlat = 59.2"), &[("goal", "x/y and lat/lon", "either x and y, or lat and lon, not both")]),
        s(replace("x = 80.0\ny = 0.0\n", "x = 80.0\n"), &[("goal", "-", "both x and y, or both lat and lon")]),
        s(replace("x = 80.0\ny = 0.0", "x = 180.0\ny = 0.0"), &[("goal", "(180.00, 0.00)", "a position inside the map bounds")]),
        s(replace("x = 80.0\ny = 0.0", "x = inf\ny = 0.0"), &[("goal.x", "inf", "a finite number")]),
        s(replace("x = 80.0\ny = 0.0", "x = 80.0\ny = -inf"), &[("goal.y", "-inf", "a finite number")]),
        s(replace("x = 80.0\ny = 0.0\nheading = 0.0", "x = 80.0\ny = 0.0\nheading = nan"), &[("goal.heading", "NaN", "a finite number")]),
        s(parked_set("x = 40.0", "x = inf"), &[("static_obstacle[0].x", "inf", "a finite number")]),
        s(parked_set("y = 10.0", "y = nan"), &[("static_obstacle[0].y", "NaN", "a finite number")]),
        s(parked_set("radius = 1.0", "radius = 0.0"), &[("static_obstacle[0].radius", "0", "a number greater than 0")]),
        s(with("[[static_obstacle]]\nx = 1.0\ny = 0.0\nradius = 2.0"), &[("static_obstacle[0]", "(1, 0, r 2)", "an obstacle that does not overlap the truck at the start")]),
        s(with("[[static_obstacle]]\nx = 81.0\ny = 0.0\nradius = 2.0"), &[("static_obstacle[0]", "(81, 0, r 2)", "an obstacle that does not overlap the truck at the goal")]),
        s(with(&many), &[("static_obstacle + moving_obstacle", "65", "at most 64 obstacles in all")]),
        s(mover_set("x = 50.0", "x = inf"), &[("moving_obstacle[0].x", "inf", "a finite number")]),
        s(mover_set("y = 10.0", "y = -inf"), &[("moving_obstacle[0].y", "-inf", "a finite number")]),
        s(mover_set("heading = 0.0", "heading = nan"), &[("moving_obstacle[0].heading", "NaN", "a finite number")]),
        s(mover_set("speed = 2.0", "speed = 41.0"), &[("moving_obstacle[0].speed", "41", "a number from 0 to 40")]),
        s(mover_set("radius = 1.0", "radius = -1.0"), &[("moving_obstacle[0].radius", "-1", "a number greater than 0")]),
        s(mover("turn_rate = 2.5"), &[("moving_obstacle[0].turn_rate", "2.5", "a number from -2 to 2")]),
        s(mover("start_time_s = -3.0"), &[("moving_obstacle[0].start_time_s", "-3", "a number of at least 0")]),
    ];
    // The rules of each of the four radars (`RadarParams::validate`).
    for r in RADARS {
        let t = format!("sensors.{r}");
        let f = |n: &str| format!("sensors.{r}.{n}");
        v.extend([
            p(&t, "rate_hz = -0.9", &f("rate_hz"), "-0.9", "a number from 0.1 to 1000"),
            p(&t, "offset_s = -1.0", &f("offset_s"), "-1", "a number from 0 to 0.05"),
            p(&t, "rate_hz = 40.0\noffset_s = 0.03", &f("offset_s"), "0.03", "a number from 0 to 0.025"),
            p(&t, "range_m = 0.0", &f("range_m"), "0", "a number from 1 to 500"),
            p(&t, "fov_rad = -0.99", &f("fov_rad"), "-0.99", "a number from 0.01 to 6.283185307179586"),
            p(&t, "mount_x_m = inf", &f("mount_x_m"), "inf", "a finite number"),
            p(&t, "mount_yaw_rad = 7.0", &f("mount_yaw_rad"), "7", "a number from -6.283185307179586 to 6.283185307179586"),
            p(&t, "range_std_m = -1.0", &f("range_std_m"), "-1", "a number of at least 0"),
            p(&t, "bearing_std_rad = -1.0", &f("bearing_std_rad"), "-1", "a number of at least 0"),
            p(&t, "range_rate_std_mps = -1.0", &f("range_rate_std_mps"), "-1", "a number of at least 0"),
            p(&t, "radius_std_m = -1.0", &f("radius_std_m"), "-1", "a number of at least 0"),
            p(&t, "capacity = 33", &f("capacity"), "33", "a whole number from 1 to 32"),
        ]);
    }
    v
}

/// The radars of `[sensors]` (config/defaults/sensors.toml).
const RADARS: [&str; 4] = ["radar", "rear_radar", "left_radar", "right_radar"];

/// `(field, value, allowed)` of every problem loading `text` reports.
fn problems(text: &str) -> Vec<(String, String, String)> {
    match config::load_scenario_str(text, FILE) {
        Ok(_) => Vec::new(),
        Err(e) => {
            e.0.into_iter()
                .map(|c| {
                    assert_eq!(c.file, FILE, "{c}");
                    (c.field, c.value, c.allowed)
                })
                .collect()
        }
    }
}

#[test]
fn the_base_scenario_is_valid() {
    assert_eq!(problems(BASE), Vec::new());
    assert_eq!(problems(&with(MOVER)), Vec::new());
    assert_eq!(problems(&with(PARKED)), Vec::new());
}

#[test]
fn each_rule_trips_on_its_bad_value_with_its_message() {
    let mut bad = Vec::new();
    for c in cases() {
        let mut got = problems(&c.text);
        // A goal given as lat/lon lands where the conversion puts it: its value is not pinned.
        for (g, w) in got.iter_mut().zip(&c.want) {
            if w.1 == "GOAL" && g.0 == "goal" {
                g.1 = "GOAL".into();
            }
        }
        if got != c.want {
            bad.push(format!("want {:?}\n   got {got:?}", c.want));
        }
    }
    assert!(bad.is_empty(), "{} cases:\n{}", bad.len(), bad.join("\n"));
}

/// The validation code of `config/src/FILE` from `start` to `end` (or the end of the
/// file), whitespace collapsed.
fn source(file: &str, start: &str, end: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("src")
        .join(file);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let i = text
        .find(start)
        .unwrap_or_else(|| panic!("{file}: no {start:?}"));
    let body = &text[i..];
    let body = &body[..body.find(end).unwrap_or(body.len())];
    body.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The string literals of `code` with the text just before each.
fn literals(code: &str) -> Vec<(&str, &str)> {
    let parts: Vec<&str> = code.split('"').collect();
    // Odd pieces are inside quotes (the validation code has no escaped quotes in field names).
    (1..parts.len())
        .step_by(2)
        .map(|i| (parts[i - 1], parts[i]))
        .collect()
}

/// The field names of the rules in one `validate` body: `f("name")` (not the prefix handed
/// to a nested `validate`, not a format string) and `("name", self.…)` of a loop over fields.
fn rule_fields(code: &str) -> Vec<&str> {
    let pieces: Vec<&str> = code.split('"').collect();
    literals(code)
        .into_iter()
        .enumerate()
        .filter(|(k, (before, _))| {
            let after = pieces.get(2 * k + 2).copied().unwrap_or("");
            let nested = before.ends_with("validate(iss, &f(");
            let format = before.ends_with("format!(");
            let named =
                before.ends_with("f(") || before.ends_with('(') && after.starts_with(", self.");
            named && !nested && !format
        })
        .map(|(_, (_, lit))| lit)
        .collect()
}

#[test]
fn every_rule_in_the_sources_has_a_case() {
    // Rules per field, counted in the sources: `f("name")` and `("name", self.…)` in each
    // parameter table's `validate`, field-like literals in `validate_scenario`.
    let mut rules: BTreeMap<String, usize> = BTreeMap::new();
    let mut add = |code: &str, prefix: &str| {
        for name in rule_fields(code) {
            *rules.entry(format!("{prefix}.{name}")).or_default() += 1;
        }
    };
    for (file, prefix) in [
        ("vehicle.rs", "vehicle"),
        ("controller.rs", "controller"),
        ("mpc.rs", "controller.mpc"),
        ("estimator.rs", "controller.estimator"),
        ("planner.rs", "planner"),
    ] {
        add(&source(file, "fn validate(", "#[cfg(test)]"), prefix);
    }
    // sensors.rs: `SensorParams::validate` and the radar's, once per radar it is called for.
    let sensors = source("sensors.rs", "pub(crate) fn validate(", "#[cfg(test)]");
    add(&sensors, "sensors");
    let radar = source("sensors.rs", "fn validate(", "pub(crate) fn validate(");
    let radars: Vec<&str> = literals(&sensors)
        .into_iter()
        .filter(|(before, _)| before.ends_with("validate(iss, &f("))
        .map(|(_, r)| r)
        .collect();
    assert_eq!(radars, RADARS, "the radars sensors.rs validates");
    for r in &radars {
        add(&radar, &format!("sensors.{r}"));
    }
    let code = source("load.rs", "fn validate_scenario(", "let goal = goal_xy");
    for (_, lit) in literals(&code) {
        let field_like = !lit.is_empty()
            && lit
                .chars()
                .all(|c| c.is_ascii_lowercase() || c == '_' || c == '.')
            || lit.starts_with("{p}.");
        if field_like {
            *rules.entry(lit.to_string()).or_default() += 1;
        }
    }
    // The two pushes on the whole obstacle (`&p`: overlaps at the start and at the goal) and
    // the obstacle count, which are no field-like literal.
    *rules.entry("static_obstacle[0]".into()).or_default() += code.matches("iss.push( &p,").count();
    *rules
        .entry("static_obstacle + moving_obstacle".into())
        .or_default() += 1;
    assert!(
        rules.len() > 180,
        "the scan found only {} fields",
        rules.len()
    );

    // Distinct messages per field among the cases (`{p}.x` stands for either obstacle list).
    let mut covered: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for c in cases() {
        for (field, _, allowed) in &c.want {
            covered
                .entry(field.clone())
                .or_default()
                .insert(allowed.clone());
            if let Some((_, leaf)) = field.split_once("].") {
                covered
                    .entry(format!("{{p}}.{leaf}"))
                    .or_default()
                    .insert(format!("{field}: {allowed}"));
            }
        }
    }
    let missing: Vec<String> = rules
        .iter()
        .filter(|(f, n)| covered.get(*f).map_or(0, BTreeSet::len) < **n)
        .map(|(f, n)| {
            format!(
                "{f}: {n} rule(s), {} case(s)",
                covered.get(f).map_or(0, BTreeSet::len)
            )
        })
        .collect();
    assert!(
        missing.is_empty(),
        "rules without a case:\n{}",
        missing.join("\n")
    );
}
