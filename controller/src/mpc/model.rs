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

/// The elimination of `M = I − h ∂f/∂x` of one backward-Euler step (3.10.2), in the model's
/// own order: `a_b` and `c` are first-order lags, `v` and `e_i` a 2 × 2 block (the PI law) fed
/// by `a_b`, then `ψ` from `v` and `c`, then `X` and `Y` from `v` and `ψ`; and the non-zeros of
/// `h ∂f/∂u`. [`Self::solve`] is `M⁻¹ r` in about twenty operations; the condensing applies it
/// to every column of the prediction instead of multiplying by the dense `A = M⁻¹`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EulerFactors {
    inv_ab: f64,
    inv_c: f64,
    inv_v: f64,
    m_va: f64,
    m_ve: f64,
    m_ev: f64,
    m_pv: f64,
    m_pc: f64,
    m_xv: f64,
    m_xp: f64,
    m_yv: f64,
    m_yp: f64,
    hb_v_vref: f64,
    hb_ei_vref: f64,
    hb_c_cd: f64,
    hb_ab_bd: f64,
}

impl EulerFactors {
    /// `M = I` and `h ∂f/∂u = 0` (a step whose linearisation failed: `A = I`, `B = 0`).
    pub fn identity() -> Self {
        Self {
            inv_ab: 1.0,
            inv_c: 1.0,
            inv_v: 1.0,
            m_va: 0.0,
            m_ve: 0.0,
            m_ev: 0.0,
            m_pv: 0.0,
            m_pc: 0.0,
            m_xv: 0.0,
            m_xp: 0.0,
            m_yv: 0.0,
            m_yp: 0.0,
            hb_v_vref: 0.0,
            hb_ei_vref: 0.0,
            hb_c_cd: 0.0,
            hb_ab_bd: 0.0,
        }
    }

    /// `M⁻¹ r`.
    #[inline]
    pub fn solve(&self, r: &[f64; NX]) -> [f64; NX] {
        let y_ab = r[ix::AB] * self.inv_ab;
        let y_c = r[ix::C] * self.inv_c;
        let y_v = (r[ix::V] - self.m_va * y_ab - self.m_ve * r[ix::EI]) * self.inv_v;
        let y_ei = r[ix::EI] - self.m_ev * y_v;
        let y_psi = r[ix::PSI] - self.m_pv * y_v - self.m_pc * y_c;
        let y_x = r[ix::X] - self.m_xv * y_v - self.m_xp * y_psi;
        let y_y = r[ix::Y] - self.m_yv * y_v - self.m_yp * y_psi;
        [y_x, y_y, y_v, y_psi, y_c, y_ei, y_ab]
    }

    /// [`Self::solve`] applied to every column of the matrix whose rows are `rows` (all the
    /// same length, in the state order), in place: the same operations on each column as
    /// [`Self::solve`], so the same bits, but row by row, so the loop runs over contiguous
    /// memory.
    #[inline]
    pub fn solve_rows(&self, rows: [&mut [f64]; NX]) {
        let [rx, ry, rv, rpsi, rc, rei, rab] = rows;
        let len = rx.len();
        let (ry, rv, rpsi) = (&mut ry[..len], &mut rv[..len], &mut rpsi[..len]);
        let (rc, rei, rab) = (&mut rc[..len], &mut rei[..len], &mut rab[..len]);
        for c in 0..len {
            let y_ab = rab[c] * self.inv_ab;
            let y_c = rc[c] * self.inv_c;
            let y_v = (rv[c] - self.m_va * y_ab - self.m_ve * rei[c]) * self.inv_v;
            let y_ei = rei[c] - self.m_ev * y_v;
            let y_psi = rpsi[c] - self.m_pv * y_v - self.m_pc * y_c;
            rx[c] = rx[c] - self.m_xv * y_v - self.m_xp * y_psi;
            ry[c] = ry[c] - self.m_yv * y_v - self.m_yp * y_psi;
            rv[c] = y_v;
            rpsi[c] = y_psi;
            rc[c] = y_c;
            rei[c] = y_ei;
            rab[c] = y_ab;
        }
    }

    /// [`Self::solve_rows`] of the columns whose rows are `src`, written to `dst` (the same
    /// lengths): `dst = M⁻¹ src` column by column with the same operations, so the same bits as
    /// copying `src` into `dst` and solving there, in one pass over the memory instead of a
    /// copy and then a solve. (The loop body is written out as in [`Self::solve_rows`]: calling
    /// [`Self::solve`] per column keeps the bits but measured 1.08× the QP build's p50 in eight
    /// alternated deadline reports.)
    #[inline]
    pub fn solve_rows_from(&self, src: [&[f64]; NX], dst: [&mut [f64]; NX]) {
        let [sx, sy, sv, spsi, sc, sei, sab] = src;
        let [rx, ry, rv, rpsi, rc, rei, rab] = dst;
        let len = rx.len();
        let (ry, rv, rpsi) = (&mut ry[..len], &mut rv[..len], &mut rpsi[..len]);
        let (rc, rei, rab) = (&mut rc[..len], &mut rei[..len], &mut rab[..len]);
        let (sx, sy, sv, spsi) = (&sx[..len], &sy[..len], &sv[..len], &spsi[..len]);
        let (sc, sei, sab) = (&sc[..len], &sei[..len], &sab[..len]);
        for c in 0..len {
            let y_ab = sab[c] * self.inv_ab;
            let y_c = sc[c] * self.inv_c;
            let y_v = (sv[c] - self.m_va * y_ab - self.m_ve * sei[c]) * self.inv_v;
            let y_ei = sei[c] - self.m_ev * y_v;
            let y_psi = spsi[c] - self.m_pv * y_v - self.m_pc * y_c;
            rx[c] = sx[c] - self.m_xv * y_v - self.m_xp * y_psi;
            ry[c] = sy[c] - self.m_yv * y_v - self.m_yp * y_psi;
            rv[c] = y_v;
            rpsi[c] = y_psi;
            rc[c] = y_c;
            rei[c] = y_ei;
            rab[c] = y_ab;
        }
    }

    /// `r += h ∂f/∂u e_j` on the rows of [`Self::solve_rows`], at column `col`.
    #[inline]
    pub fn add_input_rows(&self, rows: &mut [&mut [f64]; NX], col: usize, j: usize) {
        match j {
            iu::VREF => {
                rows[ix::V][col] += self.hb_v_vref;
                rows[ix::EI][col] += self.hb_ei_vref;
            }
            iu::CD => rows[ix::C][col] += self.hb_c_cd,
            _ => rows[ix::AB][col] += self.hb_ab_bd,
        }
    }

    /// Column `j` of `h ∂f/∂u` (`B = M⁻¹ h ∂f/∂u`).
    #[inline]
    pub fn input_column(&self, j: usize) -> [f64; NX] {
        let mut r = [0.0; NX];
        self.add_input(&mut r, j);
        r
    }

    /// `r += h ∂f/∂u e_j`.
    #[inline]
    pub fn add_input(&self, r: &mut [f64; NX], j: usize) {
        match j {
            iu::VREF => {
                r[ix::V] += self.hb_v_vref;
                r[ix::EI] += self.hb_ei_vref;
            }
            iu::CD => r[ix::C] += self.hb_c_cd,
            _ => r[ix::AB] += self.hb_ab_bd,
        }
    }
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
        self.f_sc(x, u, x[ix::PSI].sin_cos())
    }

    /// [`Self::f`] with `(sin ψ, cos ψ)` of `x` already known.
    #[inline]
    pub fn f_sc(&self, x: &State, u: &Input, (s, c): (f64, f64)) -> State {
        let v = x[ix::V];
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
        self.jacobians_sc(x, u, x[ix::PSI].sin_cos())
    }

    /// [`Self::jacobians`] with `(sin ψ, cos ψ)` of `x` already known.
    ///
    /// The sparsity of `∂f/∂x` set here is the one [`Self::backward_euler`] eliminates by.
    #[inline]
    fn jacobians_sc(&self, x: &State, u: &Input, (sn, cs): (f64, f64)) -> (MatA, MatB) {
        let _ = u;
        let v = x[ix::V];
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
        self.backward_euler_factored(x_lin, u_lin, h)
            .map(|(_, a, b, d)| (a, b, d))
    }

    /// [`Self::backward_euler`] with the elimination it was computed by ([`EulerFactors`]):
    /// `A = (I − h ∂f/∂x)⁻¹`, `B = A h ∂f/∂u`, `d = A h (f − ∂f/∂x x_lin − ∂f/∂u u_lin)`, each by
    /// elimination in the model's own order instead of a dense inverse (a dense LU and two
    /// triangular solves per step were a fifth of the tick).
    pub fn backward_euler_factored(
        &self,
        x_lin: &State,
        u_lin: &Input,
        h: f64,
    ) -> Option<(EulerFactors, MatA, MatB, State)> {
        let sc = x_lin[ix::PSI].sin_cos();
        let (fx, fu) = self.jacobians_sc(x_lin, u_lin, sc);
        let f0 = self.f_sc(x_lin, u_lin, sc);
        // M = I − h fx, only its structural non-zeros.
        let m = |i: usize, j: usize| -h * fx[(i, j)];
        let m_ab = 1.0 + m(ix::AB, ix::AB);
        let m_c = 1.0 + m(ix::C, ix::C);
        let (m_vv, m_ve, m_va) = (1.0 + m(ix::V, ix::V), m(ix::V, ix::EI), m(ix::V, ix::AB));
        let m_ev = m(ix::EI, ix::V);
        let det_v = m_vv - m_ve * m_ev;
        let pivots_ok = [m_ab, m_c, det_v]
            .iter()
            .all(|p| p.is_finite() && *p != 0.0);
        if !pivots_ok {
            return None;
        }
        let ef = EulerFactors {
            inv_ab: 1.0 / m_ab,
            inv_c: 1.0 / m_c,
            inv_v: 1.0 / det_v,
            m_va,
            m_ve,
            m_ev,
            m_pv: m(ix::PSI, ix::V),
            m_pc: m(ix::PSI, ix::C),
            m_xv: m(ix::X, ix::V),
            m_xp: m(ix::X, ix::PSI),
            m_yv: m(ix::Y, ix::V),
            m_yp: m(ix::Y, ix::PSI),
            hb_v_vref: h * fu[(ix::V, iu::VREF)],
            hb_ei_vref: h * fu[(ix::EI, iu::VREF)],
            hb_c_cd: h * fu[(ix::C, iu::CD)],
            hb_ab_bd: h * fu[(ix::AB, iu::BD)],
        };
        let mut a = MatA::zeros();
        for j in 0..NX {
            let mut e = [0.0; NX];
            e[j] = 1.0;
            a.set_column(j, &State::from(ef.solve(&e)));
        }
        let mut b = MatB::zeros();
        for j in 0..NU {
            b.set_column(j, &State::from(ef.solve(&ef.input_column(j))));
        }
        let r = (f0 - fx * x_lin - fu * u_lin) * h;
        let d = State::from(ef.solve(&r.into()));
        Some((ef, a, b, d))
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

    /// The elimination of `backward_euler` against a dense inverse of `I − h ∂f/∂x`, forward,
    /// standing (inside the σ fade) and reversing, braked and not.
    #[test]
    fn backward_euler_matches_the_dense_inverse() {
        let m = model();
        let h = 0.1;
        let cases = [
            ([1.0, 2.0, 7.0, 0.4, 0.02, 0.5, 1.2], [8.0, 0.03, 0.7]),
            ([-3.0, 5.0, 0.1, -2.9, -0.05, -0.2, 2.0], [0.5, -0.04, 1.5]),
            ([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
            ([10.0, -4.0, -1.5, 3.1, 0.1, 0.3, 0.0], [-2.0, 0.1, 0.0]),
            ([2.0, 1.0, 25.0, 1.2, -0.01, 4.0, 0.5], [27.0, 0.0, 0.2]),
        ];
        for (x, u) in cases {
            let (x, u) = (State::from(x), Input::from(u));
            let (fx, fu) = m.jacobians(&x, &u);
            let minv = (MatA::identity() - fx * h).try_inverse().unwrap();
            let f0 = m.f(&x, &u);
            let d_ref = minv * ((f0 - fx * x - fu * u) * h);
            let (a, b, d) = m.backward_euler(&x, &u, h).unwrap();
            let close = |p: f64, q: f64| (p - q).abs() <= 1e-12 * (1.0 + q.abs());
            for i in 0..NX {
                for j in 0..NX {
                    assert!(close(a[(i, j)], minv[(i, j)]), "A[{i},{j}] at {x}");
                }
                for j in 0..NU {
                    let r = (minv * fu * h)[(i, j)];
                    assert!(close(b[(i, j)], r), "B[{i},{j}] at {x}");
                }
                assert!(close(d[i], d_ref[i]), "d[{i}] at {x}");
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
