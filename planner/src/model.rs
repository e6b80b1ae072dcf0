//! The point-mass non-holonomic model of the high-level planner, (4.3)–(4.4) of the reference:
//! state `X_h = [X_gc, Y_gc, ψ, v]` (note: stored in this order, not the paper's `X Y v ψ`),
//! input `U_h = [a, δ_wheel]`, and
//! `Ẋ = v cos ψ, Ẏ = v sin ψ, ψ̇ = v tan(δ) / l, v̇ = a`.
//!
//! One interval of the discretised problem holds the input constant for `h` seconds and is
//! integrated with [`INTERVAL_SUBSTEPS`] classical Runge–Kutta steps, so that re-simulating the
//! planned inputs reproduces the planned nodes to well below a centimetre.

// Index loops mirror the equations' subscripts.
#![allow(clippy::needless_range_loop)]

/// State `[x, y, ψ, v]`.
pub type State = [f64; 4];
/// Input `[a, δ]`.
pub type Input = [f64; 2];

/// Runge–Kutta steps per interval.
pub const INTERVAL_SUBSTEPS: usize = 2;

/// Right-hand side (4.4) with wheelbase `l`.
#[inline]
pub fn rhs(x: &State, u: &Input, l: f64) -> State {
    let (s, c) = x[2].sin_cos();
    [x[3] * c, x[3] * s, x[3] * u[1].tan() / l, u[0]]
}

/// One classical Runge–Kutta step of length `dt`.
#[inline]
pub fn rk4(x: &State, u: &Input, dt: f64, l: f64) -> State {
    let add = |a: &State, k: &State, f: f64| {
        [
            a[0] + f * k[0],
            a[1] + f * k[1],
            a[2] + f * k[2],
            a[3] + f * k[3],
        ]
    };
    let k1 = rhs(x, u, l);
    let k2 = rhs(&add(x, &k1, 0.5 * dt), u, l);
    let k3 = rhs(&add(x, &k2, 0.5 * dt), u, l);
    let k4 = rhs(&add(x, &k3, dt), u, l);
    let mut out = *x;
    for i in 0..4 {
        out[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    out
}

/// The interval map `F(x, u, h)`: input held for `h` seconds.
#[inline]
pub fn interval(x: &State, u: &Input, h: f64, l: f64) -> State {
    let dt = h / INTERVAL_SUBSTEPS as f64;
    let mut y = *x;
    for _ in 0..INTERVAL_SUBSTEPS {
        y = rk4(&y, u, dt, l);
    }
    y
}

/// Jacobians of [`interval`]: `(∂F/∂x, ∂F/∂u, ∂F/∂h)`. The model is invariant to translation,
/// so the X and Y columns of `∂F/∂x` are unit vectors; the other five columns are forward
/// differences (six interval evaluations instead of the fourteen of central differences on
/// every column; truncation error ~1e-7, far below what the SCP model needs).
pub fn interval_jacobians(
    x: &State,
    u: &Input,
    h: f64,
    l: f64,
) -> ([[f64; 4]; 4], [[f64; 2]; 4], [f64; 4]) {
    let mut a = [[0.0; 4]; 4];
    let mut b = [[0.0; 2]; 4];
    let mut c = [0.0; 4];
    a[0][0] = 1.0;
    a[1][1] = 1.0;
    let ex = 1e-7;
    let f0 = interval(x, u, h, l);
    for j in 2..4 {
        let mut xp = *x;
        xp[j] += ex;
        let fp = interval(&xp, u, h, l);
        for i in 0..4 {
            a[i][j] = (fp[i] - f0[i]) / ex;
        }
    }
    for j in 0..2 {
        let mut up = *u;
        up[j] += ex;
        let fp = interval(x, &up, h, l);
        for i in 0..4 {
            b[i][j] = (fp[i] - f0[i]) / ex;
        }
    }
    let fp = interval(x, u, h + ex, l);
    for i in 0..4 {
        c[i] = (fp[i] - f0[i]) / ex;
    }
    (a, b, c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_curvature_arc_matches_closed_form() {
        // v = 3 m/s, tan δ / l = 0.1 1/m: a circle of radius 10 m.
        let l: f64 = 3.6;
        let delta = (0.1f64 * l).atan();
        let mut x = [0.0, 0.0, 0.0, 3.0];
        for _ in 0..10 {
            x = interval(&x, &[0.0, delta], 0.5, l);
        }
        let psi: f64 = 0.1 * 15.0;
        assert!((x[2] - psi).abs() < 1e-9);
        assert!((x[0] - 10.0 * psi.sin()).abs() < 1e-4);
        assert!((x[1] - 10.0 * (1.0 - psi.cos())).abs() < 1e-4);
    }

    #[test]
    fn jacobian_matches_a_finite_step() {
        let l = 3.6;
        let x = [1.0, 2.0, 0.3, 2.0];
        let u = [0.4, 0.2];
        let (a, b, c) = interval_jacobians(&x, &u, 0.6, l);
        let dx = [0.01, -0.02, 0.01, 0.03];
        let du = [0.02, -0.01];
        let dh = 0.01;
        let f0 = interval(&x, &u, 0.6, l);
        let mut xp = x;
        for i in 0..4 {
            xp[i] += dx[i];
        }
        let f1 = interval(&xp, &[u[0] + du[0], u[1] + du[1]], 0.6 + dh, l);
        for i in 0..4 {
            let mut lin = f0[i] + c[i] * dh;
            for j in 0..4 {
                lin += a[i][j] * dx[j];
            }
            for j in 0..2 {
                lin += b[i][j] * du[j];
            }
            assert!((lin - f1[i]).abs() < 2e-3, "row {i}: {lin} vs {}", f1[i]);
        }
    }
}
