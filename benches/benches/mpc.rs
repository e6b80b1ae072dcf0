//! Low-level MPC timing: criterion benches of the QP build, the QP solve (cold and warm) and
//! the full MPC step (N = 40, 10 static and 3 moving obstacles, closed loop against the MPC's
//! own 7-state model), then a per-tick distribution over 10 000 closed-loop ticks printed as
//! p50 / p99 / p99.9 / max, with and without move blocking.
//!
//! `cargo bench -p benches --bench mpc`

use controller::mpc::model::{ix, Input, State, TruckModel};
use controller::mpc::obstacles::predict;
use controller::mpc::qp::ActiveSetSolver;
use controller::mpc::{LowLevelMpc, MpcInput, MpcOutput};
use criterion::{criterion_group, Criterion};
use ipc_types::{
    EgoEstimate, MapObstacle, MapSnapshot, MotionModel, PathMsg, PathPoint, PathStatus, Pose,
    Track, TrackList,
};
use std::f64::consts::{FRAC_PI_2, PI};
use std::hint::black_box;
use std::time::Instant;

fn params(extra: &str) -> config::Params {
    let text = format!(
        "name = \"bench\"\nseed = 1\nduration_s = 60.0\n[map]\nx_min = -50.0\nx_max = 250.0\n\
         y_min = -100.0\ny_max = 100.0\n[start]\nx = 0.0\ny = 0.0\nheading = 0.0\n[goal]\n\
         x = 200.0\ny = 0.0\nheading = 0.0\n[controller]\nkind = \"mpc\"\n{extra}"
    );
    config::load_scenario_str(&text, "bench.toml")
        .unwrap()
        .params
}

fn straight_path(len: f64, v: f64) -> PathMsg {
    let mut p = PathMsg {
        request_id: 1,
        status: PathStatus::NewPath,
        ..Default::default()
    };
    let n = (len / 0.5) as usize + 1;
    let (acc, mut t, mut pv) = (0.6, 0.0, 0.0f64);
    for i in 0..n {
        let s = i as f64 * 0.5;
        let sp = v
            .min((2.0 * acc * s).sqrt())
            .min((2.0 * acc * (len - s)).sqrt());
        if i > 0 {
            t += 0.5 / (0.5 * (sp + pv)).max(0.05);
        }
        pv = sp;
        p.points[i] = PathPoint {
            t,
            x: s,
            y: 0.0,
            heading: 0.0,
            speed: sp,
            curvature: 0.0,
        };
    }
    p.count = n as u32;
    p
}

struct World {
    path: PathMsg,
    map: MapSnapshot,
    movers: [Track; 3],
}

fn world() -> World {
    let mut map = MapSnapshot::default();
    for i in 0..10 {
        let side = if i % 2 == 0 { 1.0 } else { -1.0 };
        map.obstacles[i] = MapObstacle {
            x: 15.0 + 9.0 * i as f64,
            y: side * (4.6 + 0.3 * (i % 3) as f64),
            radius: 1.0,
            id: i as u32,
            hits: 4,
        };
    }
    map.count = 10;
    let cv = |id, x, y, h, v| Track {
        x,
        y,
        heading: h,
        speed: v,
        radius: 1.0,
        id,
        model: MotionModel::ConstantVelocity,
        ..Default::default()
    };
    World {
        path: straight_path(200.0, 8.0),
        map,
        movers: [
            cv(1, 45.0, 20.0, -FRAC_PI_2, 2.5),
            cv(2, 70.0, -24.0, FRAC_PI_2, 3.0),
            cv(3, 150.0, 1.5, PI, 2.0),
        ],
    }
}

/// The closed loop: state, tracks at time t.
struct Loop {
    mpc: LowLevelMpc,
    model: TruckModel,
    x: State,
    t: f64,
    lap_t0: f64,
    dt: f64,
    tracks: TrackList,
    out: MpcOutput,
    tick: u64,
}

impl Loop {
    fn new(p: &config::Params) -> Self {
        Self {
            mpc: LowLevelMpc::new(p).unwrap(),
            model: TruckModel::new(&p.vehicle),
            x: State::zeros(),
            t: 0.0,
            lap_t0: 0.0,
            dt: 1.0 / p.controller.rate_hz,
            tracks: TrackList::default(),
            out: MpcOutput::default(),
            tick: 0,
        }
    }

    fn prepare(&mut self, w: &World) {
        if self.x[ix::X] > 198.0 || self.t - self.lap_t0 > 60.0 {
            self.x = State::zeros();
            self.lap_t0 = self.t;
        }
        self.tracks.count = 0;
        for (i, m) in w.movers.iter().enumerate() {
            let (px, py, ph) = predict(m, self.t - self.lap_t0);
            self.tracks.tracks[i] = Track {
                x: px,
                y: py,
                heading: ph,
                ..*m
            };
            self.tracks.count += 1;
        }
    }

    fn estimate(&self) -> EgoEstimate {
        EgoEstimate {
            pose: Pose {
                x: self.x[ix::X],
                y: self.x[ix::Y],
                heading: self.x[ix::PSI],
                speed: self.x[ix::V],
            },
            curvature: self.x[ix::C],
            ..Default::default()
        }
    }

    fn advance(&mut self) {
        let a = self.out.actuation;
        let u = Input::from([a.vref_mps, a.curvature_demand_1pm, a.brake_demand_mps2]);
        self.x = self.model.integrate_plant(&self.x, &u, self.dt, 2);
        self.t += self.dt;
        self.tick += 1;
    }

    /// One full tick; returns the step's wall time [µs].
    fn tick(&mut self, w: &World) -> f64 {
        self.prepare(w);
        let input = MpcInput {
            estimate: self.estimate(),
            path: &w.path,
            map: &w.map,
            tracks: &self.tracks,
            tick: self.tick,
            time_s: self.t,
        };
        let t0 = Instant::now();
        self.mpc.step(&input, &mut self.out);
        let us = t0.elapsed().as_secs_f64() * 1e6;
        self.advance();
        us
    }
}

fn bench(c: &mut Criterion) {
    let w = world();
    let p = params("");
    let mut lp = Loop::new(&p);
    // Drive to a state with obstacles and a method engaged.
    for _ in 0..250 {
        lp.tick(&w);
    }
    let mut g = c.benchmark_group("mpc");
    g.bench_function("full_step_closed_loop", |b| {
        b.iter(|| black_box(lp.tick(&w)))
    });
    let mut lp = Loop::new(&p);
    for _ in 0..250 {
        lp.tick(&w);
    }
    lp.prepare(&w);
    let tracks = lp.tracks;
    let est = lp.estimate();
    let (t, tick) = (lp.t, lp.tick);
    g.bench_function("qp_build", |b| {
        b.iter(|| {
            let input = MpcInput {
                estimate: est,
                path: &w.path,
                map: &w.map,
                tracks: &tracks,
                tick,
                time_s: t,
            };
            black_box(lp.mpc.build_only(&input))
        })
    });
    let qp = lp.mpc.qp().clone();
    let mut solver = ActiveSetSolver::new(qp.cap_n(), qp.cap_m());
    g.bench_function("qp_solve_cold", |b| {
        b.iter(|| black_box(solver.solve(&qp, 1000, false)))
    });
    solver.solve(&qp, 1000, false);
    g.bench_function("qp_solve_warm", |b| {
        b.iter(|| black_box(solver.solve(&qp, 1000, true)))
    });
    g.finish();
    eprintln!(
        "QP size at the bench point: {} variables, {} rows",
        qp.n, qp.m
    );
}

fn pct(v: &mut [f64], q: f64) -> f64 {
    let i = ((v.len() as f64 - 1.0) * q).round() as usize;
    v[i]
}

/// 10 000 closed-loop ticks: step, build and solve distributions [µs].
fn distribution(label: &str, p: &config::Params) {
    let w = world();
    let mut lp = Loop::new(p);
    let n = 10_000;
    let mut not_solved = 0usize;
    let (mut step, mut build, mut solve) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    let (mut active_ticks, mut max_iter, mut lat2) = (0usize, 0u32, 0.0);
    for _ in 0..100 {
        lp.tick(&w);
    }
    for _ in 0..n {
        step.push(lp.tick(&w));
        if lp.out.methods[..lp.out.method_count]
            .iter()
            .any(|m| m.method.is_some())
        {
            active_ticks += 1;
        }
        max_iter = max_iter.max(lp.out.iterations);
        lat2 += lp.x[ix::Y] * lp.x[ix::Y];
        // The step's own timing of its final QP build and solve.
        build.push(lp.out.build_ns as f64 * 1e-3);
        solve.push(lp.out.solve_ns as f64 * 1e-3);
        if lp.out.status != controller::mpc::MpcStatus::Solved {
            not_solved += 1;
        }
    }
    let period_us = 1e6 / p.controller.rate_hz;
    for (name, v) in [
        ("step", &mut step),
        ("qp_build", &mut build),
        ("qp_solve", &mut solve),
    ] {
        v.sort_by(|a, b| a.partial_cmp(b).unwrap());
        eprintln!(
            "{label} {name:9}: p50 {:7.1} µs  p99 {:7.1} µs  p99.9 {:7.1} µs  max {:7.1} µs  (period {period_us:.0} µs)",
            pct(v, 0.5),
            pct(v, 0.99),
            pct(v, 0.999),
            v[v.len() - 1]
        );
    }
    eprintln!(
        "{label}: {n} ticks, {active_ticks} with a moving-obstacle method engaged, {not_solved} \
         fallback/stop ticks, max iterations per tick {max_iter}, RMS |y| {:.3} m",
        (lat2 / n as f64).sqrt()
    );
}

criterion_group!(benches, bench);

fn main() {
    benches();
    criterion::Criterion::default()
        .configure_from_args()
        .final_summary();
    distribution("blocking (8 blocks)", &params(""));
    distribution(
        "no blocking (40 blocks)",
        &params("[controller.mpc]\nmove_blocking = false"),
    );
}
