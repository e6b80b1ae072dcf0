//! The truck model of section 2.3: 7 states (X, Y, v, ψ, c, e_i, F_brake), 3 commands (vRef,
//! brake demand b_d, curvature demand c_d), its derivative, and the fixed-step RK4 and
//! backward-Euler (3.10.2) steps the plant integrates it with.
//!
//! Equations, with the reference's numbers:
//! - (2.1) `a_x = (F_pt − F_roll − F_air − F_grav − F_brake) / m`
//! - (2.2) `F_roll = m (c_r1 + c_r2 v²)`, (2.3) `F_air = ½ c_w A ρ v|v|`, (2.4)
//!   `F_grav = m g sin α`
//! - (2.5)–(2.7) kinematics `Ẋ = v cos ψ`, `Ẏ = v sin ψ`, `ψ̇ = v c`, with the side-slip angle
//!   β = 0: a kinematic model (no tyre forces), as the reference uses it for planning.
//! - (2.8) cruise controller `F_pt = m (K_p (vRef − v) + K_i e_i)`, `ė_i = vRef − v`, the force
//!   per mass clamped to `[−max_engine_brake, max_drive]` (mirrored in reverse gear, vRef < 0),
//!   with conditional-integration anti-windup: `e_i` is frozen while the unclamped output is
//!   beyond a limit and the error would drive it further out.
//! - (2.9) `Ḟ_brake = (m / T_b)(b_d − F_brake / m)`, b_d clamped to `[0, max_brake_demand]`.
//! - (2.10) `ċ = (c_d − c) / T_steer`, c_d clamped to ±max_curvature and ċ to
//!   ±max_curvature_rate.
//!
//! # Resistances near standstill
//! (2.1)–(2.4) are written for forward motion. Rolling resistance, the service brake and engine
//! braking are *resistive* forces: they act against the direction of motion and can bring the
//! truck to a stop but never reverse it (Coulomb friction). The model therefore splits the
//! forces into
//! - driving forces that may change the direction of motion: gravity along the slope, and the
//!   powertrain force when it pushes in the direction of the selected gear (the sign of vRef:
//!   forward for vRef > 0, reverse for vRef < 0);
//! - resistive magnitudes: `m (c_r1 + c_r2 v²)`, `F_brake`, and the powertrain force when it acts
//!   against the motion (engine braking);
//! - with vRef = 0 (no gear to drive in) a powertrain force along the motion is dropped (clutch
//!   open): a truck asked to stop is never pushed on by a wound-up integrator;
//! - air drag, which is smooth through v = 0 and needs no special case.
//!
//! At v = 0 the truck stays stopped (`v̇ = 0`) while the driving forces do not exceed the
//! resistances (static friction), and the steps below stop the truck exactly at v = 0 when a
//! step would cross zero under resistive forces. A truck with vRef = 0 that has come to rest
//! therefore stays at exactly v = 0 (bit for bit) on a flat road, and on a slope while the brake
//! holds it; with vRef < 0 it stops and then drives backwards.
//!
//! Speed is kept inside `[min_speed, max_speed]`: `v̇` is cut to 0 at a limit and each step
//! clamps `v`.

use config::VehicleParams;
use ipc_types::TruckState;

/// How the powertrain acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Powertrain {
    /// The cruise controller (2.8) tracks vRef.
    #[default]
    CruiseControl,
    /// Clutch open: `F_pt = 0` and the integrator is frozen (for coast-down tests and for the
    /// coasting deceleration of (2.1)–(2.4)).
    Coast,
}

/// The three commands of Table 2.1, as the plant applies them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Inputs {
    /// Reference speed vRef for the cruise controller [m/s].
    pub vref: f64,
    /// Brake demand b_d [m/s²] (deceleration, ≥ 0; clamped to `[0, max_brake_demand]`).
    pub brake_demand: f64,
    /// Curvature demand c_d [1/m] (clamped to ±max_curvature).
    pub curvature_demand: f64,
    /// Cruise control or coasting.
    pub powertrain: Powertrain,
}

/// Status of one backward-Euler step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImplicitStatus {
    /// Newton iterations used.
    pub iterations: u32,
    /// True when the last Newton update was below the tolerance.
    pub converged: bool,
}

/// Number of states.
pub const NX: usize = 7;
type Vec7 = [f64; NX];

/// The truck model with its constants taken from [`VehicleParams`] once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruckModel {
    mass: f64,
    c_r1: f64,
    c_r2: f64,
    /// ½ c_w A ρ / m [1/m].
    air_per_mass: f64,
    /// g sin α [m/s²].
    grav_accel: f64,
    k_p: f64,
    k_i: f64,
    max_drive: f64,
    max_engine_brake: f64,
    t_b: f64,
    t_steer: f64,
    min_speed: f64,
    max_speed: f64,
    max_curvature: f64,
    max_curvature_rate: f64,
    max_brake_demand: f64,
}

fn to_arr(x: &TruckState) -> Vec7 {
    [x.x, x.y, x.v, x.psi, x.c, x.e_i, x.f_brake]
}

fn from_arr(a: &Vec7) -> TruckState {
    TruckState {
        x: a[0],
        y: a[1],
        v: a[2],
        psi: a[3],
        c: a[4],
        e_i: a[5],
        f_brake: a[6],
    }
}

fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

impl TruckModel {
    /// The model of the truck described by `p`.
    pub fn new(p: &VehicleParams) -> Self {
        Self {
            mass: p.mass_kg,
            c_r1: p.c_r1,
            c_r2: p.c_r2,
            air_per_mass: 0.5 * p.c_w * p.front_area_m2 * p.air_density_kgpm3 / p.mass_kg,
            grav_accel: p.gravity_mps2 * p.road_slope_rad.sin(),
            k_p: p.k_p,
            k_i: p.k_i,
            max_drive: p.max_drive_accel_mps2,
            max_engine_brake: p.max_engine_brake_mps2,
            t_b: p.t_b_s,
            t_steer: p.t_steer_s,
            min_speed: p.min_speed_mps,
            max_speed: p.max_speed_mps,
            max_curvature: p.max_curvature_1pm,
            max_curvature_rate: p.max_curvature_rate_1pms,
            max_brake_demand: p.max_brake_demand_mps2,
        }
    }

    /// Vehicle mass [kg].
    pub fn mass(&self) -> f64 {
        self.mass
    }

    /// Clamps the commands to what the actuators accept (vRef to the speed range, b_d to
    /// `[0, max_brake_demand]`, c_d to ±max_curvature). Non-finite values become 0.
    pub fn clamp_inputs(&self, u: &Inputs) -> Inputs {
        let fin = |v: f64| if v.is_finite() { v } else { 0.0 };
        Inputs {
            vref: fin(u.vref).clamp(self.min_speed, self.max_speed),
            brake_demand: fin(u.brake_demand).clamp(0.0, self.max_brake_demand),
            curvature_demand: fin(u.curvature_demand)
                .clamp(-self.max_curvature, self.max_curvature),
            powertrain: u.powertrain,
        }
    }

    /// The deceleration of a coasting truck (F_pt = 0, no brake) at speed `v > 0` by
    /// (2.1)–(2.4): `−(c_r1 + c_r2 v²) − ½ c_w A ρ v² / m − g sin α` [m/s²].
    pub fn coasting_accel(&self, v: f64) -> f64 {
        -(self.c_r1 + self.c_r2 * v * v) - self.air_per_mass * v * v - self.grav_accel
    }

    /// Powertrain force per mass after saturation, and `ė_i` after anti-windup (2.8).
    fn cruise(&self, x: &Vec7, u: &Inputs) -> (f64, f64) {
        if u.powertrain == Powertrain::Coast {
            return (0.0, 0.0);
        }
        let err = u.vref - x[2];
        let unsat = self.k_p * err + self.k_i * x[5];
        let (lo, hi) = if u.vref < 0.0 {
            (-self.max_drive, self.max_engine_brake)
        } else {
            (-self.max_engine_brake, self.max_drive)
        };
        let a_pt = unsat.clamp(lo, hi);
        let winding_up = (unsat > hi && err > 0.0) || (unsat < lo && err < 0.0);
        (a_pt, if winding_up { 0.0 } else { err })
    }

    /// Longitudinal acceleration `v̇` (2.1) with the standstill rules of the module doc.
    fn accel(&self, x: &Vec7, a_pt: f64, u: &Inputs) -> f64 {
        let v = x[2];
        let (a_traction, a_engine_brake) = if a_pt * u.vref > 0.0 {
            (a_pt, 0.0)
        } else if v != 0.0 && a_pt * v < 0.0 {
            (0.0, a_pt.abs())
        } else {
            (0.0, 0.0)
        };
        let a_drive = a_traction - self.grav_accel;
        let a_res = self.c_r1 + self.c_r2 * v * v + x[6].max(0.0) / self.mass + a_engine_brake;
        let a_air = self.air_per_mass * v * v.abs();
        let a = if v != 0.0 {
            a_drive - sign(v) * a_res - a_air
        } else if a_drive.abs() <= a_res {
            0.0
        } else {
            a_drive - sign(a_drive) * a_res
        };
        if (v >= self.max_speed && a > 0.0) || (v <= self.min_speed && a < 0.0) {
            0.0
        } else {
            a
        }
    }

    fn deriv_arr(&self, x: &Vec7, u: &Inputs) -> Vec7 {
        let (a_pt, de_i) = self.cruise(x, u);
        let v = x[2];
        let (sin_psi, cos_psi) = x[3].sin_cos();
        let b_d = u.brake_demand.clamp(0.0, self.max_brake_demand);
        let c_d = u
            .curvature_demand
            .clamp(-self.max_curvature, self.max_curvature);
        let c_dot =
            ((c_d - x[4]) / self.t_steer).clamp(-self.max_curvature_rate, self.max_curvature_rate);
        [
            v * cos_psi,
            v * sin_psi,
            self.accel(x, a_pt, u),
            v * x[4],
            c_dot,
            de_i,
            (self.mass / self.t_b) * (b_d - x[6] / self.mass),
        ]
    }

    /// The time derivative of the state: each field of the result holds the rate of the field
    /// of the same name (`x` holds Ẋ, `v` holds v̇ = a_x, ...).
    pub fn derivative(&self, x: &TruckState, u: &Inputs) -> TruckState {
        from_arr(&self.deriv_arr(&to_arr(x), u))
    }

    /// Longitudinal acceleration a_x (2.1) at state `x` under `u` [m/s²].
    pub fn longitudinal_accel(&self, x: &TruckState, u: &Inputs) -> f64 {
        let a = to_arr(x);
        let (a_pt, _) = self.cruise(&a, u);
        self.accel(&a, a_pt, u)
    }

    /// The standstill and limit rules applied after a step from `old` to `new`: a step whose
    /// speed crosses (or leaves) zero is cut to exactly v = 0 unless the net force at v = 0
    /// pushes the truck in the new direction; speed and curvature are clamped to their ranges.
    fn finish_step(&self, old: &Vec7, new: &mut Vec7, u: &Inputs) {
        let (v0, v1) = (old[2], new[2]);
        if sign(v1) != sign(v0) && v1 != 0.0 {
            let mut at_rest = *new;
            at_rest[2] = 0.0;
            let (a_pt, _) = self.cruise(&at_rest, u);
            let a0 = self.accel(&at_rest, a_pt, u);
            if a0 == 0.0 || sign(a0) != sign(v1) {
                new[2] = 0.0;
            }
        }
        new[2] = new[2].clamp(self.min_speed, self.max_speed);
        new[4] = new[4].clamp(-self.max_curvature, self.max_curvature);
    }

    /// One classical fixed-step 4th-order Runge–Kutta step of length `h` [s] with the commands
    /// held, followed by the standstill and limit rules.
    pub fn rk4_step(&self, x: &TruckState, u: &Inputs, h: f64) -> TruckState {
        let x0 = to_arr(x);
        let k1 = self.deriv_arr(&x0, u);
        let k2 = self.deriv_arr(&axpy(&x0, 0.5 * h, &k1), u);
        let k3 = self.deriv_arr(&axpy(&x0, 0.5 * h, &k2), u);
        let k4 = self.deriv_arr(&axpy(&x0, h, &k3), u);
        let mut x1 = [0.0; NX];
        for i in 0..NX {
            x1[i] = x0[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        self.finish_step(&x0, &mut x1, u);
        from_arr(&x1)
    }

    /// One backward-Euler step (3.10.2): solves `x₊ = x + h f(x₊, u)` with Newton's method on
    /// `g(z) = z − x − h f(z, u)`, a forward-difference Jacobian (7 extra derivative
    /// evaluations per iteration) and Gaussian elimination with partial pivoting. Starts from
    /// the forward-Euler point, stops when the largest scaled update is below 1e-13 or after
    /// 12 iterations (the status says which); then the standstill and limit rules.
    pub fn backward_euler_step(
        &self,
        x: &TruckState,
        u: &Inputs,
        h: f64,
    ) -> (TruckState, ImplicitStatus) {
        const MAX_ITER: u32 = 12;
        const TOL: f64 = 1e-13;
        let x0 = to_arr(x);
        let mut z = axpy(&x0, h, &self.deriv_arr(&x0, u));
        let mut status = ImplicitStatus {
            iterations: 0,
            converged: false,
        };
        for it in 1..=MAX_ITER {
            let fz = self.deriv_arr(&z, u);
            let mut r = [0.0; NX];
            for i in 0..NX {
                r[i] = -(z[i] - x0[i] - h * fz[i]);
            }
            // J_g = I − h ∂f/∂z, column by column.
            let mut jac = [[0.0; NX]; NX];
            for j in 0..NX {
                let d = 1e-7 * z[j].abs().max(1.0);
                let mut zp = z;
                zp[j] += d;
                let fp = self.deriv_arr(&zp, u);
                for i in 0..NX {
                    jac[i][j] = -h * (fp[i] - fz[i]) / d;
                }
                jac[j][j] += 1.0;
            }
            let dz = solve7(jac, r);
            let mut step = 0.0f64;
            for i in 0..NX {
                z[i] += dz[i];
                step = step.max(dz[i].abs() / z[i].abs().max(1.0));
            }
            status.iterations = it;
            if !step.is_finite() {
                break;
            }
            if step < TOL {
                status.converged = true;
                break;
            }
        }
        self.finish_step(&x0, &mut z, u);
        (from_arr(&z), status)
    }
}

fn axpy(x: &Vec7, a: f64, k: &Vec7) -> Vec7 {
    let mut r = *x;
    for i in 0..NX {
        r[i] += a * k[i];
    }
    r
}

/// Solves `a x = b` (7×7) by Gaussian elimination with partial pivoting; a singular pivot gives
/// a zero update in that row instead of a division by zero.
#[allow(clippy::needless_range_loop)]
fn solve7(mut a: [[f64; NX]; NX], mut b: Vec7) -> Vec7 {
    for col in 0..NX {
        let mut piv = col;
        for row in col + 1..NX {
            if a[row][col].abs() > a[piv][col].abs() {
                piv = row;
            }
        }
        a.swap(col, piv);
        b.swap(col, piv);
        let p = a[col][col];
        if p.abs() < 1e-300 {
            continue;
        }
        for row in col + 1..NX {
            let f = a[row][col] / p;
            if f != 0.0 {
                for k in col..NX {
                    a[row][k] -= f * a[col][k];
                }
                b[row] -= f * b[col];
            }
        }
    }
    let mut x = [0.0; NX];
    for row in (0..NX).rev() {
        let mut s = b[row];
        for k in row + 1..NX {
            s -= a[row][k] * x[k];
        }
        let p = a[row][row];
        x[row] = if p.abs() < 1e-300 { 0.0 } else { s / p };
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solve7_matches_a_known_solution() {
        let mut a = [[0.0; NX]; NX];
        for (i, row) in a.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = if i == j {
                    4.0
                } else {
                    1.0 / (1.0 + i as f64 + j as f64)
                };
            }
        }
        // Swap two rows' dominance to force pivoting.
        a.swap(0, 3);
        let x_true = [1.0, -2.0, 3.0, 0.5, -0.25, 7.0, 0.0];
        let mut b = [0.0; NX];
        for i in 0..NX {
            for j in 0..NX {
                b[i] += a[i][j] * x_true[j];
            }
        }
        let x = solve7(a, b);
        for i in 0..NX {
            assert!((x[i] - x_true[i]).abs() < 1e-12, "{i}: {}", x[i]);
        }
    }
}
