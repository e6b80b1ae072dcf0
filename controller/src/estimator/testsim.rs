//! Test harness only (not used by the controller): a small truth simulator for the estimator's
//! tests and benches, independent of `plant-sim`. A kinematic truck (x, y, ψ, v, c of 2.3, rear
//! axle reference, curvature rate-limited), obstacles moving with the models of 3.7, and noisy
//! sensors with the rates and σ of `config/defaults/sensors.toml`, packed into [`SensorFrame`]s exactly
//! as the plant sends them (every sample of the period `(t_{k-1}, t_k]`).
//!
//! It allocates freely (it is not the hot path).

use config::SensorParams;
use ipc_types::geometry::{wrap_angle, LocalFrame};
use ipc_types::{
    Header, ImuSample, RadarDetection, SensorFrame, Source, WheelSpeedSample, MAX_IMU_PER_FRAME,
    MAX_RADAR_DETECTIONS, MAX_WHEEL_PER_FRAME,
};

/// The compiled-in default parameters (loads a minimal scenario).
pub fn default_params() -> config::Params {
    default_loaded().params
}

/// A minimal scenario with the compiled-in defaults.
pub fn default_loaded() -> config::Loaded {
    const TEXT: &str = r#"
name = "estimator_test"
seed = 1
duration_s = 60.0
[map]
x_min = -200.0
x_max = 400.0
y_min = -200.0
y_max = 200.0
[start]
x = 0.0
y = 0.0
heading = 0.0
[goal]
x = 100.0
y = 0.0
heading = 0.0
"#;
    config::load_scenario_str(TEXT, "estimator_test").expect("test scenario loads")
}

/// xorshift64* with Box–Muller normals (deterministic per seed).
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// A generator from `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let r = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
        (r >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * core::f64::consts::PI * u2).cos()
    }
}

/// A true obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimObstacle {
    /// X [m].
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Heading [rad].
    pub heading: f64,
    /// Speed [m/s].
    pub speed: f64,
    /// Turn rate [rad/s].
    pub turn_rate: f64,
    /// Radius [m].
    pub radius: f64,
}

impl SimObstacle {
    /// A static obstacle.
    pub fn fixed(x: f64, y: f64, radius: f64) -> Self {
        Self {
            x,
            y,
            heading: 0.0,
            speed: 0.0,
            turn_rate: 0.0,
            radius,
        }
    }
    /// True when it moves.
    pub fn moving(&self) -> bool {
        self.speed != 0.0
    }
    fn step(&mut self, h: f64) {
        let pm = self.heading + 0.5 * h * self.turn_rate;
        self.x += h * self.speed * pm.cos();
        self.y += h * self.speed * pm.sin();
        self.heading = wrap_angle(self.heading + h * self.turn_rate);
    }
}

/// The true truck (2.3, kinematic part).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SimTruck {
    /// X [m].
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Heading [rad].
    pub psi: f64,
    /// Speed [m/s].
    pub v: f64,
    /// Curvature [1/m].
    pub c: f64,
}

/// The truth simulator.
#[derive(Debug, Clone)]
pub struct TruthSim {
    /// Truck.
    pub truck: SimTruck,
    /// Obstacles.
    pub obstacles: Vec<SimObstacle>,
    /// Time [ns].
    pub t_ns: u64,
    /// Constant gyro bias added to the IMU yaw rate [rad/s].
    pub gyro_bias: f64,
    /// Probability per scan of one clutter detection.
    pub clutter_probability: f64,
    /// Sensor set-up.
    pub sensors: SensorParams,
    /// Local frame of the GPS conversion.
    pub frame: LocalFrame,
    rng: Rng,
    next: [u64; 4],
    tick: u64,
    accel_now: f64,
}

const SUB_NS: u64 = 1_000_000;

impl TruthSim {
    /// A simulator with the truck at `truck`.
    pub fn new(sensors: &SensorParams, frame: LocalFrame, truck: SimTruck, seed: u64) -> Self {
        let per = |hz: f64| (1e9 / hz).round() as u64;
        Self {
            truck,
            obstacles: Vec::new(),
            t_ns: 0,
            gyro_bias: 0.0,
            clutter_probability: 0.0,
            sensors: sensors.clone(),
            frame,
            rng: Rng::new(seed),
            next: [
                per(sensors.imu.rate_hz),
                per(sensors.wheel_speed.rate_hz),
                per(sensors.gps.rate_hz),
                per(sensors.radar.rate_hz),
            ],
            tick: 0,
            accel_now: 0.0,
        }
    }

    /// Advances by `period_ns` with longitudinal acceleration `accel` and curvature command
    /// `c_cmd` (rate-limited to 0.19 1/(m s)), and returns every sensor sample of the period.
    pub fn tick(&mut self, period_ns: u64, accel: f64, c_cmd: f64) -> SensorFrame {
        let mut f = SensorFrame::default();
        let end = self.t_ns + period_ns;
        self.accel_now = accel;
        while self.t_ns < end {
            let h = SUB_NS as f64 * 1e-9;
            let tr = &mut self.truck;
            let dc = (c_cmd - tr.c).clamp(-0.19 * h, 0.19 * h);
            let w = tr.v * tr.c;
            let pm = tr.psi + 0.5 * h * w;
            tr.x += h * tr.v * pm.cos();
            tr.y += h * tr.v * pm.sin();
            tr.psi = wrap_angle(tr.psi + h * w);
            tr.v = (tr.v + h * accel).max(0.0);
            tr.c += dc;
            for o in &mut self.obstacles {
                o.step(h);
            }
            self.t_ns += SUB_NS;
            self.sample(&mut f);
        }
        self.tick += 1;
        f.header = Header::new(Source::PlantSim, self.tick, self.t_ns);
        f.tick = self.tick;
        f
    }

    fn sample(&mut self, f: &mut SensorFrame) {
        let t = self.t_ns;
        let s = self.sensors.clone();
        let per = |hz: f64| (1e9 / hz).round() as u64;
        if t >= self.next[0] {
            self.next[0] += per(s.imu.rate_hz);
            let i = f.imu_count as usize;
            if i < MAX_IMU_PER_FRAME {
                let w = self.truck.v * self.truck.c;
                f.imu[i] = ImuSample {
                    t_ns: t,
                    yaw_rate_radps: w
                        + self.gyro_bias
                        + s.imu.yaw_rate_std_radps * self.rng.normal(),
                    accel_long_mps2: self.accel_now + s.imu.accel_std_mps2 * self.rng.normal(),
                    accel_lat_mps2: self.truck.v * w + s.imu.accel_std_mps2 * self.rng.normal(),
                };
                f.imu_count += 1;
            }
        }
        if t >= self.next[1] {
            self.next[1] += per(s.wheel_speed.rate_hz);
            let i = f.wheel_count as usize;
            if i < MAX_WHEEL_PER_FRAME {
                f.wheel[i] = WheelSpeedSample {
                    t_ns: t,
                    speed_mps: self.truck.v + s.wheel_speed.std_mps * self.rng.normal(),
                };
                f.wheel_count += 1;
            }
        }
        if t >= self.next[2] {
            self.next[2] += per(s.gps.rate_hz);
            let x = self.truck.x + s.gps.position_std_m * self.rng.normal();
            let y = self.truck.y + s.gps.position_std_m * self.rng.normal();
            let (lat, lon) = self.frame.to_wgs84(x, y);
            f.gps.t_ns = t;
            f.gps.lat_deg = lat;
            f.gps.lon_deg = lon;
            f.gps.heading_rad =
                wrap_angle(self.truck.psi + s.gps.heading_std_rad * self.rng.normal());
            f.gps.valid = true;
        }
        if t >= self.next[3] {
            self.next[3] += per(s.radar.rate_hz);
            self.scan(f, t);
        }
    }

    fn scan(&mut self, f: &mut SensorFrame, t: u64) {
        let r = self.sensors.radar.clone();
        let tr = self.truck;
        let (sp, cp) = tr.psi.sin_cos();
        let rx = tr.x + r.mount_x_m * cp;
        let ry = tr.y + r.mount_x_m * sp;
        let w = tr.v * tr.c;
        let rvx = tr.v * cp - w * r.mount_x_m * sp;
        let rvy = tr.v * sp + w * r.mount_x_m * cp;
        let mut list: Vec<RadarDetection> = Vec::new();
        for o in &self.obstacles {
            let dx = o.x - rx;
            let dy = o.y - ry;
            let d = dx.hypot(dy);
            let range = d - o.radius;
            let bearing = wrap_angle(dy.atan2(dx) - tr.psi);
            if range <= 0.0 || range > r.range_m || bearing.abs() > 0.5 * r.fov_rad {
                continue;
            }
            let (ux, uy) = (dx / d, dy / d);
            let ovx = o.speed * o.heading.cos();
            let ovy = o.speed * o.heading.sin();
            let rr = ux * (ovx - rvx) + uy * (ovy - rvy);
            list.push(RadarDetection {
                range_m: range + r.range_std_m * self.rng.normal(),
                bearing_rad: bearing + r.bearing_std_rad * self.rng.normal(),
                range_rate_mps: rr + r.range_rate_std_mps * self.rng.normal(),
                radius_m: (o.radius + r.radius_std_m * self.rng.normal()).max(0.05),
            });
        }
        if self.rng.uniform() < self.clutter_probability {
            list.push(RadarDetection {
                range_m: 3.0 + (r.range_m - 3.0) * self.rng.uniform(),
                bearing_rad: (self.rng.uniform() - 0.5) * r.fov_rad,
                range_rate_mps: (self.rng.uniform() - 0.5) * 20.0,
                radius_m: 0.2 + 2.0 * self.rng.uniform(),
            });
        }
        list.sort_by(|a, b| a.range_m.total_cmp(&b.range_m));
        let cap = (r.capacity as usize).min(MAX_RADAR_DETECTIONS);
        f.radar.t_ns = t;
        f.radar.valid = true;
        f.radar.overflow = list.len().saturating_sub(cap) as u32;
        f.radar.count = list.len().min(cap) as u32;
        for (slot, d) in f.radar.detections.iter_mut().zip(list.iter()) {
            *slot = *d;
        }
    }
}

/// Acceleration towards `target_v` limited to `max_accel`.
pub fn speed_control(v: f64, target_v: f64, max_accel: f64) -> f64 {
    ((target_v - v) * 1.0).clamp(-max_accel, max_accel)
}
