//! Prediction model of the low-level MPC: the 7-state truck model of 2.3 / (4.6)–(4.7),
//! linearised (3.14) and discretised with backward Euler (3.10.2).
//!
//! State `x = [X, Y, v, ψ, c, e_i, a_b]` and input `u = [vRef, c_d, b_d]` (4.6). The brake state is
//! kept as a deceleration `a_b = F_brake / m_v` [m/s²] instead of a force, which keeps the QP well
//! scaled; (2.9) becomes `ȧ_b = (b_d − a_b) / T_b`. The kinematics (2.5)–(2.6) are taken at the
//! rear axle with zero side slip (β = 0, the kinematic single-track model), so `Ẋ = v cos ψ`,
//! `Ẏ = v sin ψ`, `ψ̇ = v c`. The cruise controller is the PI law (2.8) with
//! `ė_i = vRef − v`; the driving resistances are (2.2)–(2.4).
//!
//! Near standstill the resistances and the brake would push a linear model backwards, so the
//! rolling resistance and the brake act through `σ(v) = clamp(v / V_EPS, −1, 1)`: full strength
//! above `V_EPS` = 0.3 m/s, fading to zero at standstill (a braked truck stays at v = 0).
//!
//! [`TruckModel::f`] is the smooth model the QP is built from; [`TruckModel::f_plant`] adds the
//! saturations a real truck has (powertrain force, steering rate, input ranges) and is used for
//! the controller's internal estimate of the unmeasured states `e_i` and `a_b` and by test
//! simulations.

use config::VehicleParams;
use nalgebra::{SMatrix, SVector};

/// Number of states.
pub const NX: usize = 7;
/// Number of inputs.
pub const NU: usize = 3;
/// Speed below which rolling resistance and brake fade out [m/s].
pub const V_EPS: f64 = 0.3;

/// State vector `[X, Y, v, ψ, c, e_i, a_b]`.
pub type State = SVector<f64, NX>;
/// Input vector `[vRef, c_d, b_d]`.
pub type Input = SVector<f64, NU>;
/// 7 × 7 matrix.
pub type MatA = SMatrix<f64, NX, NX>;
/// 7 × 3 matrix.
pub type MatB = SMatrix<f64, NX, NU>;

/// State indices.
pub mod ix {
    /// X [m].
    pub const X: usize = 0;
    /// Y [m].
    pub const Y: usize = 1;
    /// Speed v [m/s].
    pub const V: usize = 2;
    /// Heading ψ [rad].
    pub const PSI: usize = 3;
    /// Curvature c [1/m].
    pub const C: usize = 4;
    /// Cruise-controller integral e_i [m].
    pub const EI: usize = 5;
    /// Brake deceleration a_b = F_brake / m_v [m/s²].
    pub const AB: usize = 6;
}

/// Input indices.
pub mod iu {
    /// vRef [m/s].
    pub const VREF: usize = 0;
    /// Curvature demand c_d [1/m].
    pub const CD: usize = 1;
    /// Brake demand b_d [m/s²].
    pub const BD: usize = 2;
}

/// The truck model's constants, taken from [`VehicleParams`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruckModel {
    /// K_p of (2.8) [1/s].
    pub k_p: f64,
    /// K_i of (2.8) [1/s²].
    pub k_i: f64,
    /// c_r1 of (2.2) [m/s²].
    pub c_r1: f64,
    /// c_r2 of (2.2) plus the air drag (2.3) divided by the mass [1/m].
    pub k_v2: f64,
    /// g sin α of (2.4) [m/s²].
    pub grade: f64,
    /// T_steer of (2.10) [s].
    pub t_steer: f64,
    /// T_b of (2.9) [s].
    pub t_b: f64,
    /// Largest powertrain acceleration [m/s²].
    pub max_drive: f64,
    /// Largest powertrain deceleration [m/s²].
    pub max_engine_brake: f64,
    /// Largest |c| and |c_d| [1/m].
    pub max_curvature: f64,
    /// Largest |ċ| [1/(m s)].
    pub max_curvature_rate: f64,
    /// Largest b_d [m/s²].
    pub max_brake: f64,
    /// Speed range [m/s].
    pub v_min: f64,
    /// Speed range [m/s].
    pub v_max: f64,
}

#[inline]
fn sigma(v: f64) -> (f64, f64) {
    if v >= V_EPS {
        (1.0, 0.0)
    } else if v <= -V_EPS {
        (-1.0, 0.0)
    } else {
        (v / V_EPS, 1.0 / V_EPS)
    }
}

impl TruckModel {
    /// The model of a truck with parameters `p`.
    pub fn new(p: &VehicleParams) -> Self {
        Self {
            k_p: p.k_p,
            k_i: p.k_i,
            c_r1: p.c_r1,
            k_v2: p.c_r2 + 0.5 * p.c_w * p.front_area_m2 * p.air_density_kgpm3 / p.mass_kg,
            grade: p.gravity_mps2 * p.road_slope_rad.sin(),
            t_steer: p.t_steer_s,
            t_b: p.t_b_s,
            max_drive: p.max_drive_accel_mps2,
            max_engine_brake: p.max_engine_brake_mps2,
            max_curvature: p.max_curvature_1pm,
            max_curvature_rate: p.max_curvature_rate_1pms,
            max_brake: p.max_brake_demand_mps2,
            v_min: p.min_speed_mps,
            v_max: p.max_speed_mps,
        }
    }

    /// Powertrain acceleration of the PI cruise controller (2.8), unsaturated.
    #[inline]
    pub fn powertrain(&self, x: &State, u: &Input) -> f64 {
        self.k_p * (u[iu::VREF] - x[ix::V]) + self.k_i * x[ix::EI]
    }

    /// Driving resistances (2.2)–(2.4) and the brake, as a deceleration [m/s²].
    #[inline]
    fn resistance(&self, v: f64, a_b: f64) -> f64 {
        let (s, _) = sigma(v);
        (self.c_r1 + a_b) * s + self.k_v2 * v * v.abs() + self.grade
    }

    /// `ẋ = f(x, u)`, the smooth model of (4.7) (no saturations).
    pub fn f(&self, x: &State, u: &Input) -> State {
        let v = x[ix::V];
        let (s, c) = x[ix::PSI].sin_cos();
        State::from([
            v * c,
            v * s,
            self.powertrain(x, u) - self.resistance(v, x[ix::AB]),
            v * x[ix::C],
            (u[iu::CD] - x[ix::C]) / self.t_steer,
            u[iu::VREF] - v,
            (u[iu::BD] - x[ix::AB]) / self.t_b,
        ])
    }

    /// `ẋ` of the truck with its saturations: powertrain force (its range mirrored in reverse
    /// gear), steering rate and input ranges.
    pub fn f_plant(&self, x: &State, u: &Input) -> State {
        let mut uu = *u;
        uu[iu::CD] = uu[iu::CD].clamp(-self.max_curvature, self.max_curvature);
        uu[iu::BD] = uu[iu::BD].clamp(0.0, self.max_brake);
        let mut d = self.f(x, &uu);
        // Mirrored in reverse gear (vRef < 0), as the plant's cruise controller is.
        let (lo, hi) = if uu[iu::VREF] < 0.0 {
            (-self.max_drive, self.max_engine_brake)
        } else {
            (-self.max_engine_brake, self.max_drive)
        };
        let pt = self.powertrain(x, &uu).clamp(lo, hi);
        d[ix::V] = pt - self.resistance(x[ix::V], x[ix::AB]);
        d[ix::C] = d[ix::C].clamp(-self.max_curvature_rate, self.max_curvature_rate);
        d
    }

    /// Jacobians `(∂f/∂x, ∂f/∂u)` of [`Self::f`] at `(x, u)` (3.14).
    pub fn jacobians(&self, x: &State, u: &Input) -> (MatA, MatB) {
        let _ = u;
        let v = x[ix::V];
        let (sn, cs) = x[ix::PSI].sin_cos();
        let (sg, dsg) = sigma(v);
        let mut a = MatA::zeros();
        a[(ix::X, ix::V)] = cs;
        a[(ix::X, ix::PSI)] = -v * sn;
        a[(ix::Y, ix::V)] = sn;
        a[(ix::Y, ix::PSI)] = v * cs;
        a[(ix::V, ix::V)] = -self.k_p - (self.c_r1 + x[ix::AB]) * dsg - 2.0 * self.k_v2 * v.abs();
        a[(ix::V, ix::EI)] = self.k_i;
        a[(ix::V, ix::AB)] = -sg;
        a[(ix::PSI, ix::V)] = x[ix::C];
        a[(ix::PSI, ix::C)] = v;
        a[(ix::C, ix::C)] = -1.0 / self.t_steer;
        a[(ix::EI, ix::V)] = -1.0;
        a[(ix::AB, ix::AB)] = -1.0 / self.t_b;
        let mut b = MatB::zeros();
        b[(ix::V, iu::VREF)] = self.k_p;
        b[(ix::C, iu::CD)] = 1.0 / self.t_steer;
        b[(ix::EI, iu::VREF)] = 1.0;
        b[(ix::AB, iu::BD)] = 1.0 / self.t_b;
        (a, b)
    }

    /// One backward-Euler step (3.10.2) `x⁺ = x + h f(x⁺, u)`, linearised (3.14) about
    /// `(x_lin, u_lin)`: returns `(A, B, d)` with `x⁺ ≈ A x + B u + d`, exact when `x_lin`
    /// solves the implicit equation. `None` when `I − h ∂f/∂x` is singular.
    pub fn backward_euler(
        &self,
        x_lin: &State,
        u_lin: &Input,
        h: f64,
    ) -> Option<(MatA, MatB, State)> {
        let (fx, fu) = self.jacobians(x_lin, u_lin);
        let f0 = self.f(x_lin, u_lin);
        let m = MatA::identity() - fx * h;
        let minv = m.try_inverse()?;
        let a = minv;
        let b = minv * fu * h;
        let d = minv * ((f0 - fx * x_lin - fu * u_lin) * h);
        Some((a, b, d))
    }

    /// Integrates the saturated model [`Self::f_plant`] over `dt` with `substeps` RK4 steps.
    pub fn integrate_plant(&self, x: &State, u: &Input, dt: f64, substeps: usize) -> State {
        let n = substeps.max(1);
        let h = dt / n as f64;
        let mut s = *x;
        for _ in 0..n {
            let k1 = self.f_plant(&s, u);
            let k2 = self.f_plant(&(s + k1 * (0.5 * h)), u);
            let k3 = self.f_plant(&(s + k2 * (0.5 * h)), u);
            let k4 = self.f_plant(&(s + k3 * h), u);
            s += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            s[ix::C] = s[ix::C].clamp(-self.max_curvature, self.max_curvature);
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> TruckModel {
        let p = config::load_scenario_str(
            include_str!("../../../scenarios/straight.toml"),
            "straight.toml",
        )
        .unwrap()
        .params;
        TruckModel::new(&p.vehicle)
    }

    #[test]
    fn jacobians_match_finite_differences() {
        let m = model();
        let x = State::from([1.0, 2.0, 7.0, 0.4, 0.02, 0.5, 1.2]);
        let u = Input::from([8.0, 0.03, 0.7]);
        let (a, b) = m.jacobians(&x, &u);
        let e = 1e-6;
        for j in 0..NX {
            let mut xp = x;
            xp[j] += e;
            let mut xm = x;
            xm[j] -= e;
            let col = (m.f(&xp, &u) - m.f(&xm, &u)) / (2.0 * e);
            for i in 0..NX {
                assert!((col[i] - a[(i, j)]).abs() < 1e-6, "A[{i},{j}]");
            }
        }
        for j in 0..NU {
            let mut up = u;
            up[j] += e;
            let mut um = u;
            um[j] -= e;
            let col = (m.f(&x, &up) - m.f(&x, &um)) / (2.0 * e);
            for i in 0..NX {
                assert!((col[i] - b[(i, j)]).abs() < 1e-6, "B[{i},{j}]");
            }
        }
    }

    #[test]
    fn backward_euler_is_implicit_and_exact_at_its_point() {
        let m = model();
        let x = State::from([0.0, 0.0, 5.0, 0.1, 0.01, 0.2, 0.0]);
        let u = Input::from([6.0, 0.02, 0.0]);
        let h = 0.1;
        // Solve the implicit equation by Newton iterations using the linearisation itself.
        let mut xn = x + m.f(&x, &u) * h;
        for _ in 0..20 {
            let (a, b, d) = m.backward_euler(&xn, &u, h).unwrap();
            xn = a * x + b * u + d;
        }
        let resid = xn - x - m.f(&xn, &u) * h;
        assert!(resid.norm() < 1e-12, "{resid}");
        let (a, b, d) = m.backward_euler(&xn, &u, h).unwrap();
        assert!((a * x + b * u + d - xn).norm() < 1e-12);
    }
}
