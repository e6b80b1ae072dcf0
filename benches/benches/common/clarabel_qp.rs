//! A `DenseQp` of the MPC as a clarabel problem, and the reference settings: shared by the
//! `qp_peers` bench and `tests/tests/mpc_qp_vs_clarabel.rs` (which includes this file by
//! `#[path]`, so the conversion exists once).
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSettingsBuilder};
use controller::mpc::qp::DenseQp;

/// `min ½zᵀPz + gᵀz, Az + s = b, s ≥ 0` (one non-negative cone over all rows).
pub struct ClarabelQp {
    /// `P`: the Hessian's upper triangle, CSC.
    pub p: CscMatrix<f64>,
    /// Linear cost.
    pub g: Vec<f64>,
    /// Constraint matrix, CSC.
    pub a: CscMatrix<f64>,
    /// Right-hand side.
    pub b: Vec<f64>,
}

/// `qp` in clarabel's form.
pub fn to_clarabel(qp: &DenseQp) -> ClarabelQp {
    let n = qp.n;
    let m = qp.m;
    let (mut colptr, mut rowval, mut nzval) = (vec![0usize], vec![], vec![]);
    for j in 0..n {
        for i in 0..=j {
            let v = qp.h_at(i, j);
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(n, n, colptr, rowval, nzval);
    let (mut colptr, mut rowval, mut nzval) = (vec![0usize], vec![], vec![]);
    for j in 0..n {
        for i in 0..m {
            let v = qp.row(i)[j];
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(m, n, colptr, rowval, nzval);
    ClarabelQp {
        p,
        g: qp.g[..n].to_vec(),
        a,
        b: qp.b[..m].to_vec(),
    }
}

/// The reference settings: verbose off, gap and feasibility tolerances 1e-12, 400 iterations.
pub fn reference_settings() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-12)
        .tol_gap_rel(1e-12)
        .tol_feas(1e-12)
        .tol_ktratio(1e-10)
        .max_iter(400)
        .build()
        .expect("clarabel settings")
}
