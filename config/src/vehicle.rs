//! Truck model constants of section 2.3 (defaults and their sources in `config/defaults/vehicle.toml`).

use crate::validate::Issues;
use ipc_types::geometry::Footprint;
use serde::Deserialize;

/// Every constant of the truck model of 2.3 plus its command limits.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleParams {
    /// Vehicle mass m_v [kg].
    pub mass_kg: f64,
    /// Wheelbase l [m].
    pub wheelbase_m: f64,
    /// Overall length [m].
    pub length_m: f64,
    /// Overall width [m].
    pub width_m: f64,
    /// Distance from the rear axle (reference point) back to the rear end [m].
    pub rear_overhang_m: f64,
    /// Front area A_a [m²].
    pub front_area_m2: f64,
    /// Air-drag coefficient c_w [-].
    pub c_w: f64,
    /// Air density ρ_a [kg/m³].
    pub air_density_kgpm3: f64,
    /// Rolling resistance constant c_r1 [m/s²] in F_roll = m (c_r1 + c_r2 v²) (2.2).
    pub c_r1: f64,
    /// Rolling resistance constant c_r2 [1/m] in (2.2).
    pub c_r2: f64,
    /// Road slope α [rad], uphill positive (2.4).
    pub road_slope_rad: f64,
    /// Gravity g [m/s²].
    pub gravity_mps2: f64,
    /// Cruise-controller proportional gain K_p [1/s] (2.8).
    pub k_p: f64,
    /// Cruise-controller integral gain K_i [1/s²] (2.8).
    pub k_i: f64,
    /// Largest powertrain acceleration F_powertrain / m [m/s²].
    pub max_drive_accel_mps2: f64,
    /// Largest powertrain (engine-brake) deceleration [m/s²].
    pub max_engine_brake_mps2: f64,
    /// Brake time constant T_b [s] (2.9).
    pub t_b_s: f64,
    /// Steering time constant T_steer [s] (2.10).
    pub t_steer_s: f64,
    /// Lowest speed (reversing) [m/s].
    pub min_speed_mps: f64,
    /// Highest speed [m/s].
    pub max_speed_mps: f64,
    /// Largest steering angle [rad].
    pub max_steer_angle_rad: f64,
    /// Largest steering rate [rad/s].
    pub max_steer_rate_radps: f64,
    /// Largest curvature magnitude [1/m] (tan(max steering angle) / wheelbase).
    pub max_curvature_1pm: f64,
    /// Largest curvature rate magnitude [1/(m·s)].
    pub max_curvature_rate_1pms: f64,
    /// Largest brake demand b_d [m/s²].
    pub max_brake_demand_mps2: f64,
    /// ECU controlled stop when no fresh command arrives: vRef ramps to 0 at this rate [m/s²].
    pub ecu_stop_decel_mps2: f64,
    /// ECU controlled stop: brake demand applied meanwhile [m/s²].
    pub ecu_stop_brake_mps2: f64,
}

impl VehicleParams {
    /// The rectangular footprint about the rear-axle reference point.
    pub fn footprint(&self) -> Footprint {
        Footprint {
            front_m: self.length_m - self.rear_overhang_m,
            rear_m: self.rear_overhang_m,
            half_width_m: 0.5 * self.width_m,
        }
    }

    pub(crate) fn validate(&self, iss: &mut Issues, p: &str) {
        let f = |n: &str| format!("{p}.{n}");
        iss.range(&f("mass_kg"), self.mass_kg, 500.0, 100_000.0);
        iss.range(&f("wheelbase_m"), self.wheelbase_m, 1.0, 10.0);
        iss.range(&f("length_m"), self.length_m, 1.0, 30.0);
        iss.range(&f("width_m"), self.width_m, 0.5, 4.0);
        iss.range(
            &f("rear_overhang_m"),
            self.rear_overhang_m,
            0.0,
            self.length_m.max(0.0),
        );
        iss.positive(&f("front_area_m2"), self.front_area_m2);
        iss.non_negative(&f("c_w"), self.c_w);
        iss.positive(&f("air_density_kgpm3"), self.air_density_kgpm3);
        iss.non_negative(&f("c_r1"), self.c_r1);
        iss.non_negative(&f("c_r2"), self.c_r2);
        iss.range(&f("road_slope_rad"), self.road_slope_rad, -0.3, 0.3);
        iss.positive(&f("gravity_mps2"), self.gravity_mps2);
        iss.positive(&f("k_p"), self.k_p);
        iss.non_negative(&f("k_i"), self.k_i);
        iss.positive(&f("max_drive_accel_mps2"), self.max_drive_accel_mps2);
        iss.non_negative(&f("max_engine_brake_mps2"), self.max_engine_brake_mps2);
        iss.range(&f("t_b_s"), self.t_b_s, 0.01, 5.0);
        iss.range(&f("t_steer_s"), self.t_steer_s, 0.01, 5.0);
        iss.range(&f("min_speed_mps"), self.min_speed_mps, -20.0, 0.0);
        iss.range(&f("max_speed_mps"), self.max_speed_mps, 0.1, 50.0);
        iss.range(
            &f("max_steer_angle_rad"),
            self.max_steer_angle_rad,
            0.01,
            1.2,
        );
        iss.positive(&f("max_steer_rate_radps"), self.max_steer_rate_radps);
        iss.range(&f("max_curvature_1pm"), self.max_curvature_1pm, 0.001, 1.0);
        iss.positive(&f("max_curvature_rate_1pms"), self.max_curvature_rate_1pms);
        iss.range(
            &f("max_brake_demand_mps2"),
            self.max_brake_demand_mps2,
            0.1,
            15.0,
        );
        iss.range(
            &f("ecu_stop_decel_mps2"),
            self.ecu_stop_decel_mps2,
            0.1,
            10.0,
        );
        iss.range(
            &f("ecu_stop_brake_mps2"),
            self.ecu_stop_brake_mps2,
            0.0,
            self.max_brake_demand_mps2.max(0.0),
        );
    }
}
