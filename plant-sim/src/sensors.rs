//! The sensors of section 2.2, simulated from the truth with seeded Gaussian noise, and the
//! fault injections of [`config::sensors::FaultParams`].
//!
//! - GPS (2.2.1): WGS84 latitude/longitude of the reference point (rear axle) through the map's
//!   [`LocalFrame`], plus heading; independent Gaussian noise per local axis and on heading.
//! - Wheel speed (2.2.4): signed vehicle speed plus noise.
//! - IMU (2.2.3): yaw rate `v c` (2.6), longitudinal acceleration `a_x` (2.1) and lateral
//!   acceleration `v² c`, each plus noise. The accelerations are kinematic (gravity-compensated):
//!   the slope's `g sin α` is not added to the longitudinal value.
//! - Radar (2.2.2): mounted `mount_x_m` ahead of the rear axle on the centre line, facing
//!   `mount_yaw_rad` from the heading (the front radar 0, the rear radar π; each can be
//!   disabled). An active obstacle (static or moving) is detected when the nearest point of its
//!   circle is within `range_m` of the radar and some part of it is within ±fov/2 (its centre's
//!   bearing less its angular half-width asin(r/d): a big obstacle beside the truck reflects
//!   from the part in the beam). Each
//!   detection reports range to the nearest point, bearing of the centre, range rate (rate of
//!   change of that range, from both velocities including the radar's yaw-induced lateral
//!   velocity) and radius, each plus noise; the list is ordered nearest first (by the reported
//!   range, ties by obstacle id), cut at `capacity`, and the rest is counted in `overflow`.
//!   Bearings are relative to the vehicle heading for both radars.
//!
//! Sample times are whole multiples of each sensor's period (`round(1e9 / rate_hz)` ns) from
//! t = 0, each radar's shifted by its `offset_s` (radars are not synchronised, and the map
//! takes at most one detection per obstacle and scan time). A sample taken at a time between two integration sub-steps uses the truth linearly
//! interpolated between them (exact at the defaults, whose periods are multiples of 1 ms).
//!
//! Faults: during `[gps_dropout_start_s, +gps_dropout_duration_s)` no GPS fix is produced; the
//! first fix at or after `gps_jump_at_s` has `gps_jump_m` added to its X (a single outlier);
//! each radar scan carries, with probability `radar_clutter_probability`, one clutter detection
//! at a uniformly random range and bearing inside the field of view (range rate of a stationary
//! reflector); at `nan_at_s` the first sample of every sensor has NaN in every measured field
//! (radar: in every detection; an empty scan gets one all-NaN detection), once.
//!
//! Noise is drawn for every sample in a fixed order (also for GPS samples lost in a dropout), from
//! one stream per sensor ([`crate::rng::streams`]).

use crate::model::{Inputs, TruckModel};
use crate::rng::{streams, Rng};
use crate::world::World;
use config::SensorParams;
use ipc_types::geometry::{wrap_angle, LocalFrame};
use ipc_types::{
    GpsFix, ImuSample, RadarDetection, SensorFrame, TruckState, WheelSpeedSample,
    MAX_IMU_PER_FRAME, MAX_RADAR_DETECTIONS, MAX_WHEEL_PER_FRAME, MAX_WORLD_OBSTACLES, NUM_RADARS,
};

/// Radius reported for a clutter detection is drawn uniformly from this range [m].
const CLUTTER_RADIUS_M: (f64, f64) = (0.2, 1.0);

/// A sensor rate that does not fit the [`SensorFrame`] of one control period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RateTooHigh {
    /// Which sensor.
    pub sensor: &'static str,
    /// Samples one control period can hold at most at this rate.
    pub per_period: u64,
    /// Slots in the frame.
    pub capacity: u64,
}

/// Counts of what the sensors produced and lost so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SensorStats {
    /// GPS fixes produced.
    pub gps_fixes: u64,
    /// GPS fixes suppressed by the dropout fault.
    pub gps_dropped: u64,
    /// Wheel-speed samples produced.
    pub wheel_samples: u64,
    /// IMU samples produced.
    pub imu_samples: u64,
    /// Radar scans produced.
    pub radar_scans: u64,
    /// Radar objects not reported because the list was full (sum over scans).
    pub radar_overflow: u64,
    /// Clutter detections injected.
    pub clutter_detections: u64,
    /// Samples that found their frame slot taken (cannot happen after a successful `new`).
    pub samples_lost: u64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Schedule {
    period_ns: u64,
    offset_ns: u64,
    next: u64,
}

impl Schedule {
    fn new(rate_hz: f64) -> Self {
        Self::with_offset(rate_hz, 0.0)
    }
    /// Samples at `offset_s + k / rate_hz` (the offset is taken modulo the period).
    fn with_offset(rate_hz: f64, offset_s: f64) -> Self {
        let period_ns = ((1e9 / rate_hz).round() as u64).max(1);
        let offset_ns = if offset_s.is_finite() && offset_s > 0.0 {
            ((offset_s * 1e9).round() as u64) % period_ns
        } else {
            0
        };
        Self {
            period_ns,
            offset_ns,
            next: 0,
        }
    }
    fn next_time(&self) -> u64 {
        self.next
            .saturating_mul(self.period_ns)
            .saturating_add(self.offset_ns)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Gps,
    Wheel,
    Imu,
    /// Radar `i` of [`SensorParams::radars`] (0: the front radar).
    Radar(u8),
}

impl Kind {
    fn index(self) -> usize {
        match self {
            Kind::Gps => 0,
            Kind::Wheel => 1,
            Kind::Imu => 2,
            Kind::Radar(i) => 3 + i as usize,
        }
    }
}

/// Sensor kinds with a NaN fault flag: GPS, wheel, IMU and every radar.
const KINDS: usize = 3 + NUM_RADARS;

#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Candidate {
    det: RadarDetection,
    id: u32,
}

/// All sensors with their noise generators, schedules and fault state.
#[derive(Debug, Clone)]
pub struct Sensors {
    p: SensorParams,
    origin: LocalFrame,
    gps: Schedule,
    wheel: Schedule,
    imu: Schedule,
    radar: [Schedule; NUM_RADARS],
    rng_gps: Rng,
    rng_wheel: Rng,
    rng_imu: Rng,
    rng_radar: [Rng; NUM_RADARS],
    rng_clutter: [Rng; NUM_RADARS],
    gps_dropout_ns: Option<(u64, u64)>,
    gps_jump_at_ns: Option<u64>,
    nan_at_ns: Option<u64>,
    gps_jump_pending: bool,
    nan_pending: [bool; KINDS],
    candidates: [Candidate; MAX_WORLD_OBSTACLES + 1],
    stats: SensorStats,
}

/// A fault time in seconds as ns; negative (or non-finite) means "off".
fn fault_time(t_s: f64) -> Option<u64> {
    (t_s.is_finite() && t_s >= 0.0).then(|| (t_s * 1e9).round() as u64)
}

fn max_per_period(control_period_ns: u64, sensor_period_ns: u64) -> u64 {
    control_period_ns.div_ceil(sensor_period_ns)
}

impl Sensors {
    /// The sensors of a run seeded with `seed`, whose frames cover control periods of
    /// `control_period_ns`. Fails when a rate gives more samples per period than the frame holds
    /// (GPS and radar: one; IMU: [`MAX_IMU_PER_FRAME`]; wheel: [`MAX_WHEEL_PER_FRAME`]).
    pub fn new(
        p: &SensorParams,
        origin: LocalFrame,
        seed: u64,
        control_period_ns: u64,
    ) -> Result<Self, RateTooHigh> {
        let s = Self {
            p: p.clone(),
            origin,
            gps: Schedule::new(p.gps.rate_hz),
            wheel: Schedule::new(p.wheel_speed.rate_hz),
            imu: Schedule::new(p.imu.rate_hz),
            radar: p
                .radars()
                .map(|r| Schedule::with_offset(r.rate_hz, r.offset_s)),
            rng_gps: Rng::stream(seed, streams::GPS),
            rng_wheel: Rng::stream(seed, streams::WHEEL),
            rng_imu: Rng::stream(seed, streams::IMU),
            rng_radar: streams::RADARS.map(|(m, _)| Rng::stream(seed, m)),
            rng_clutter: streams::RADARS.map(|(_, c)| Rng::stream(seed, c)),
            gps_dropout_ns: fault_time(p.faults.gps_dropout_start_s).map(|t0| {
                (
                    t0,
                    t0 + fault_time(p.faults.gps_dropout_duration_s).unwrap_or(0),
                )
            }),
            gps_jump_at_ns: fault_time(p.faults.gps_jump_at_s),
            nan_at_ns: fault_time(p.faults.nan_at_s),
            gps_jump_pending: fault_time(p.faults.gps_jump_at_s).is_some(),
            nan_pending: [fault_time(p.faults.nan_at_s).is_some(); KINDS],
            candidates: [Candidate::default(); MAX_WORLD_OBSTACLES + 1],
            stats: SensorStats::default(),
        };
        for (sensor, sched, cap) in [
            ("sensors.gps.rate_hz", s.gps, 1),
            ("sensors.radar.rate_hz", s.radar[0], 1),
            ("sensors.rear_radar.rate_hz", s.radar[1], 1),
            ("sensors.left_radar.rate_hz", s.radar[2], 1),
            ("sensors.right_radar.rate_hz", s.radar[3], 1),
            ("sensors.imu.rate_hz", s.imu, MAX_IMU_PER_FRAME as u64),
            (
                "sensors.wheel_speed.rate_hz",
                s.wheel,
                MAX_WHEEL_PER_FRAME as u64,
            ),
        ] {
            let n = max_per_period(control_period_ns, sched.period_ns);
            if n > cap {
                return Err(RateTooHigh {
                    sensor,
                    per_period: n,
                    capacity: cap,
                });
            }
        }
        Ok(s)
    }

    /// What was produced and lost so far.
    pub fn stats(&self) -> SensorStats {
        self.stats
    }

    /// Skips the samples at t = 0 (used when the first frame is not requested).
    pub fn skip_initial(&mut self) {
        for s in [&mut self.gps, &mut self.wheel, &mut self.imu]
            .into_iter()
            .chain(self.radar.iter_mut())
        {
            if s.next == 0 {
                s.next = 1;
            }
        }
    }

    /// Writes into `frame` every sample whose time lies in `(t0_ns, t1_ns]` (or is exactly
    /// `t1_ns == t0_ns` for the samples at t = 0), given the truth `x0` at `t0_ns` and `x1` at
    /// `t1_ns`, the commands `u` held in between, and the world.
    #[allow(clippy::too_many_arguments)]
    pub fn collect(
        &mut self,
        t0_ns: u64,
        t1_ns: u64,
        x0: &TruckState,
        x1: &TruckState,
        model: &TruckModel,
        u: &Inputs,
        world: &World,
        frame: &mut SensorFrame,
    ) {
        for kind in [
            Kind::Gps,
            Kind::Wheel,
            Kind::Imu,
            Kind::Radar(0),
            Kind::Radar(1),
            Kind::Radar(2),
            Kind::Radar(3),
        ] {
            loop {
                let sched = match kind {
                    Kind::Gps => &mut self.gps,
                    Kind::Wheel => &mut self.wheel,
                    Kind::Imu => &mut self.imu,
                    Kind::Radar(i) => &mut self.radar[i as usize],
                };
                let ts = sched.next_time();
                if ts > t1_ns {
                    break;
                }
                sched.next += 1;
                if ts <= t0_ns && t1_ns != t0_ns {
                    // Belongs to an earlier interval (only if the caller left a gap).
                    continue;
                }
                let st = interpolate(t0_ns, t1_ns, x0, x1, ts);
                match kind {
                    Kind::Gps => self.sample_gps(ts, &st, frame),
                    Kind::Wheel => self.sample_wheel(ts, &st, frame),
                    Kind::Imu => self.sample_imu(ts, &st, model, u, frame),
                    Kind::Radar(i) if self.p.radars()[i as usize].enabled => {
                        self.sample_radar(ts, &st, world, frame, i as usize)
                    }
                    Kind::Radar(_) => {}
                }
            }
        }
    }

    fn take_nan(&mut self, kind: Kind, ts: u64) -> bool {
        take_nan(&mut self.nan_pending, self.nan_at_ns, kind, ts)
    }

    fn sample_gps(&mut self, ts: u64, st: &TruckState, frame: &mut SensorFrame) {
        let g = &self.p.gps;
        let nx = self.rng_gps.normal(g.position_std_m);
        let ny = self.rng_gps.normal(g.position_std_m);
        let nh = self.rng_gps.normal(g.heading_std_rad);
        if self.gps_dropout_ns.is_some_and(|(a, b)| ts >= a && ts < b) {
            self.stats.gps_dropped += 1;
            return;
        }
        let mut x = st.x + nx;
        if self.gps_jump_pending && self.gps_jump_at_ns.is_some_and(|t| ts >= t) {
            self.gps_jump_pending = false;
            x += self.p.faults.gps_jump_m;
        }
        let (mut lat, mut lon) = self.origin.to_wgs84(x, st.y + ny);
        let mut heading = wrap_angle(st.psi + nh);
        if self.take_nan(Kind::Gps, ts) {
            (lat, lon, heading) = (f64::NAN, f64::NAN, f64::NAN);
        }
        if frame.gps.valid {
            self.stats.samples_lost += 1;
        }
        frame.gps = GpsFix {
            t_ns: ts,
            lat_deg: lat,
            lon_deg: lon,
            heading_rad: heading,
            valid: true,
        };
        self.stats.gps_fixes += 1;
    }

    fn sample_wheel(&mut self, ts: u64, st: &TruckState, frame: &mut SensorFrame) {
        let mut speed = st.v + self.rng_wheel.normal(self.p.wheel_speed.std_mps);
        if self.take_nan(Kind::Wheel, ts) {
            speed = f64::NAN;
        }
        let i = frame.wheel_count as usize;
        if i >= MAX_WHEEL_PER_FRAME {
            self.stats.samples_lost += 1;
            return;
        }
        frame.wheel[i] = WheelSpeedSample {
            t_ns: ts,
            speed_mps: speed,
        };
        frame.wheel_count += 1;
        self.stats.wheel_samples += 1;
    }

    fn sample_imu(
        &mut self,
        ts: u64,
        st: &TruckState,
        model: &TruckModel,
        u: &Inputs,
        frame: &mut SensorFrame,
    ) {
        let p = &self.p.imu;
        let a_long = model.longitudinal_accel(st, u);
        let mut s = ImuSample {
            t_ns: ts,
            yaw_rate_radps: st.v * st.c + self.rng_imu.normal(p.yaw_rate_std_radps),
            accel_long_mps2: a_long + self.rng_imu.normal(p.accel_std_mps2),
            accel_lat_mps2: st.v * st.v * st.c + self.rng_imu.normal(p.accel_std_mps2),
        };
        if self.take_nan(Kind::Imu, ts) {
            s.yaw_rate_radps = f64::NAN;
            s.accel_long_mps2 = f64::NAN;
            s.accel_lat_mps2 = f64::NAN;
        }
        let i = frame.imu_count as usize;
        if i >= MAX_IMU_PER_FRAME {
            self.stats.samples_lost += 1;
            return;
        }
        frame.imu[i] = s;
        frame.imu_count += 1;
        self.stats.imu_samples += 1;
    }

    fn sample_radar(
        &mut self,
        ts: u64,
        st: &TruckState,
        world: &World,
        frame: &mut SensorFrame,
        i: usize,
    ) {
        let t_s = ts as f64 * 1e-9;
        let r = self.p.radars()[i];
        let rng_radar = &mut self.rng_radar[i];
        let rng_clutter = &mut self.rng_clutter[i];
        let scan = frame.radar_scan_mut(i);
        let kind = Kind::Radar(i as u8);
        let capacity = (r.capacity as usize).min(MAX_RADAR_DETECTIONS);
        let (sin_psi, cos_psi) = st.psi.sin_cos();
        let px = st.x + r.mount_x_m * cos_psi;
        let py = st.y + r.mount_x_m * sin_psi;
        let yaw_rate = st.v * st.c;
        let vpx = st.v * cos_psi - yaw_rate * r.mount_x_m * sin_psi;
        let vpy = st.v * sin_psi + yaw_rate * r.mount_x_m * cos_psi;
        let half_fov = 0.5 * r.fov_rad;
        let mut n = 0usize;
        for (id, spec) in world.specs().iter().enumerate() {
            let o = spec.state_at(t_s);
            if !o.active {
                continue;
            }
            let dx = o.x - px;
            let dy = o.y - py;
            let d = dx.hypot(dy);
            let range = (d - o.radius).max(0.0);
            let bearing = wrap_angle(dy.atan2(dx) - st.psi);
            let boresight = st.psi + r.mount_yaw_rad;
            if !ipc_types::geometry::circle_in_view(
                dx, dy, o.radius, boresight, r.range_m, half_fov,
            ) {
                continue;
            }
            let range_rate = if d > 0.0 {
                (dx * (o.vx - vpx) + dy * (o.vy - vpy)) / d
            } else {
                0.0
            };
            let det = RadarDetection {
                range_m: (range + rng_radar.normal(r.range_std_m)).max(0.0),
                bearing_rad: wrap_angle(bearing + rng_radar.normal(r.bearing_std_rad)),
                range_rate_mps: range_rate + rng_radar.normal(r.range_rate_std_mps),
                radius_m: (o.radius + rng_radar.normal(r.radius_std_m)).max(0.0),
            };
            self.candidates[n] = Candidate { det, id: id as u32 };
            n += 1;
        }
        let p_clutter = self.p.faults.radar_clutter_probability;
        if rng_clutter.uniform() < p_clutter {
            let bearing = wrap_angle(r.mount_yaw_rad + rng_clutter.uniform_in(-half_fov, half_fov));
            let det = RadarDetection {
                range_m: rng_clutter.uniform_in(0.5, r.range_m),
                bearing_rad: bearing,
                range_rate_mps: -st.v * bearing.cos() + rng_clutter.normal(r.range_rate_std_mps),
                radius_m: rng_clutter.uniform_in(CLUTTER_RADIUS_M.0, CLUTTER_RADIUS_M.1),
            };
            self.candidates[n] = Candidate { det, id: u32::MAX };
            n += 1;
            self.stats.clutter_detections += 1;
        }
        // In place, allocation-free; ties broken by id so the order is total and deterministic.
        self.candidates[..n].sort_unstable_by(|a, b| {
            a.det
                .range_m
                .total_cmp(&b.det.range_m)
                .then(a.id.cmp(&b.id))
        });
        let count = n.min(capacity);
        if scan.valid {
            self.stats.samples_lost += 1;
        }
        scan.t_ns = ts;
        scan.valid = true;
        scan.count = count as u32;
        scan.overflow = (n - count) as u32;
        for (slot, c) in scan.detections.iter_mut().zip(&self.candidates[..count]) {
            *slot = c.det;
        }
        for slot in scan.detections.iter_mut().skip(count) {
            *slot = RadarDetection::default();
        }
        if take_nan(&mut self.nan_pending, self.nan_at_ns, kind, ts) {
            if scan.count == 0 {
                scan.count = 1;
            }
            let nan = RadarDetection {
                range_m: f64::NAN,
                bearing_rad: f64::NAN,
                range_rate_mps: f64::NAN,
                radius_m: f64::NAN,
            };
            for slot in scan.detections.iter_mut().take(scan.count as usize) {
                *slot = nan;
            }
        }
        self.stats.radar_scans += 1;
        self.stats.radar_overflow += (n - count) as u64;
    }
}

/// True once per sensor kind: its first sample at or after the NaN fault time.
fn take_nan(pending: &mut [bool; KINDS], nan_at_ns: Option<u64>, kind: Kind, ts: u64) -> bool {
    let i = kind.index();
    if pending[i] && nan_at_ns.is_some_and(|t| ts >= t) {
        pending[i] = false;
        true
    } else {
        false
    }
}

/// The truth at `ts` between `(t0, x0)` and `(t1, x1)`, linear in every state (heading along the
/// shorter arc).
fn interpolate(t0: u64, t1: u64, x0: &TruckState, x1: &TruckState, ts: u64) -> TruckState {
    if ts >= t1 || t1 == t0 {
        return *x1;
    }
    let f = (ts - t0) as f64 / (t1 - t0) as f64;
    let l = |a: f64, b: f64| a + f * (b - a);
    TruckState {
        x: l(x0.x, x1.x),
        y: l(x0.y, x1.y),
        v: l(x0.v, x1.v),
        psi: wrap_angle(x0.psi + f * wrap_angle(x1.psi - x0.psi)),
        c: l(x0.c, x1.c),
        e_i: l(x0.e_i, x1.e_i),
        f_brake: l(x0.f_brake, x1.f_brake),
    }
}
