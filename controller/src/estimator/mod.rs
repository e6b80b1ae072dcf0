//! State and map estimation (reference 4.1, Figure 4.2): the ego EKF of 4.1.1 ([`ekf`]), the
//! map-generating algorithm of 4.1.2 ([`map`], with [`radar`] for the ego → global transform),
//! and moving-obstacle tracking with the motion models of 3.7 ([`tracker`]). [`Estimator`]
//! combines them behind one allocation-free `step` per control tick; [`eval`] computes the
//! `estimator.*` fields of `report.json` from truth on the evaluation side.
//!
//! # Per tick
//! Every sample of the [`SensorFrame`] (IMU, wheel speed, GPS, radar scan) is processed in
//! timestamp order: the EKF predicts to the sample's time and fuses it; at a radar scan's time
//! the current pose and its covariance place the detections on the global map, where each is
//! associated with a track, a mapped obstacle or a candidate (smallest Mahalanobis distance).
//! After the last sample the EKF predicts to the tick time `t_k`, and the output is written:
//! [`EgoEstimate`], [`MapSnapshot`] and [`TrackList`] at `t_k`, plus [`EstimatorCounters`].
//!
//! Non-finite values in any sensor field make that sample (or radar detection) ignored and
//! counted in `rejected_non_finite`; nothing non-finite reaches a filter.
//!
//! # Initialisation
//! By default ([`EkfInit::StartPose`]) from the scenario's start pose, which is known at start;
//! with [`EkfInit::FirstGps`] the EKF waits for the first finite GPS fix (the status is
//! [`EstimatorStatus::NotInitialised`] until then, and radar scans are skipped).

pub mod ekf;
pub mod eval;
pub mod map;
pub mod radar;
#[doc(hidden)]
pub mod testsim;
pub mod tracker;

#[cfg(doc)]
use config::estimator::EkfInit;
use config::estimator::EstimatorParams;
use config::SensorParams;
use ipc_types::geometry::LocalFrame;
use ipc_types::{
    ControllerState, EgoEstimate, MapSnapshot, Pose, RadarScan, SensorFrame, TrackList,
    MAX_IMU_PER_FRAME, MAX_RADAR_DETECTIONS, MAX_WHEEL_PER_FRAME, NUM_RADARS,
};

use ekf::{EgoEkf, EkfInitError, UpdateOutcome};
use map::{CandidateFit, MapBuilder, MapInitError, MAX_MAP_CANDIDATES};
use radar::{EgoAtScan, GlobalDetection, RadarModel};
use tracker::{Tracker, TrackerInitError};

/// Without an accepted GPS fix for this long the status is [`EstimatorStatus::DeadReckoning`]
/// [s].
pub const GPS_STALE_S: f64 = 1.0;
/// Samples one frame can carry (IMU + wheel + GPS + radar).
const MAX_EVENTS: usize = MAX_IMU_PER_FRAME + MAX_WHEEL_PER_FRAME + 1 + NUM_RADARS;

/// Everything the estimator is built from (read once at start-up).
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorSetup {
    /// Filter tuning (`[controller.estimator]`).
    pub params: EstimatorParams,
    /// Sensor noise, rates and the radar geometry (`[sensors]`).
    pub sensors: SensorParams,
    /// Local frame of the scenario map (GPS lat/lon → x/y).
    pub frame: LocalFrame,
    /// The scenario's start pose (used with [`EkfInit::StartPose`]).
    pub start: Pose,
}

impl EstimatorSetup {
    /// From the loaded parameters and the scenario.
    pub fn from_loaded(params: &config::Params, scenario: &config::Scenario) -> Self {
        Self {
            params: params.controller.estimator.clone(),
            sensors: params.sensors.clone(),
            frame: scenario.map.frame(),
            start: Pose {
                x: scenario.start.x,
                y: scenario.start.y,
                heading: scenario.start.heading,
                speed: scenario.start.speed,
            },
        }
    }
}

/// Why [`Estimator::new`] failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InitError {
    /// The EKF refused its parameters.
    Ekf(EkfInitError),
    /// The map generator refused its parameters.
    Map(MapInitError),
    /// The tracker refused its parameters.
    Tracker(TrackerInitError),
    /// The radar geometry is not finite.
    Radar,
}

/// Event counters since construction (reported; never reset).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EstimatorCounters {
    /// Samples or detections with a NaN / infinite field, ignored.
    pub rejected_non_finite: u32,
    /// GPS fixes rejected by the innovation gate.
    pub rejected_gps: u32,
    /// GPS re-initialisations after a run of rejected fixes.
    pub gps_reinits: u32,
    /// Wheel-speed samples rejected by the gate.
    pub rejected_speed: u32,
    /// Yaw-rate samples rejected by the gate.
    pub rejected_yaw_rate: u32,
    /// Samples older than the filter time (fused without prediction).
    pub out_of_order: u32,
    /// Filter updates undone for numerical reasons.
    pub numerical: u32,
    /// Confirmed static obstacles that did not fit into the map.
    pub map_overflow: u32,
    /// Detections that found no free candidate slot.
    pub candidate_overflow: u32,
    /// Candidates merged into a mapped obstacle instead of being entered twice.
    pub map_merges: u32,
    /// Candidates dropped unconfirmed (clutter).
    pub candidates_expired: u32,
    /// Tracks that found no free slot.
    pub track_overflow: u32,
    /// Tracks born.
    pub tracks_born: u32,
    /// Tracks deleted.
    pub tracks_deleted: u32,
    /// Tracks re-initialised from a new candidate near them (id kept).
    pub tracks_reacquired: u32,
    /// Radar scans the radar itself reported as overflowing (objects beyond the message).
    pub radar_overflow: u32,
}

/// What one [`Estimator::step`] writes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EstimatorOutput {
    /// Ego estimate at the tick time.
    pub ego: EgoEstimate,
    /// Static map.
    pub map: MapSnapshot,
    /// Confirmed moving-obstacle tracks at the tick time.
    pub tracks: TrackList,
    /// Counters.
    pub counters: EstimatorCounters,
}

impl EstimatorOutput {
    /// Copies the estimator's part of the per-tick [`ControllerState`] (estimate, map version
    /// and size, rejection counters, tracks); the caller sets header, tick, path and lateral
    /// error.
    pub fn write_state(&self, cs: &mut ControllerState) {
        cs.estimate = self.ego;
        cs.map_version = self.map.version;
        cs.map_count = self.map.count;
        cs.rejected_non_finite = self.counters.rejected_non_finite;
        cs.rejected_gps = self.counters.rejected_gps;
        cs.tracks = self.tracks;
    }
}

/// Outcome of one step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EstimatorStatus {
    /// Estimate from fused GPS, wheel speed and IMU.
    Ok,
    /// No GPS accepted for [`GPS_STALE_S`]: predicting on wheel speed and IMU.
    DeadReckoning,
    /// Waiting for the first GPS fix ([`EkfInit::FirstGps`]); the output is not valid.
    NotInitialised,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Imu(u8),
    Wheel(u8),
    Gps,
    /// Radar `i` (0 front, 1 rear, 2 left, 3 right).
    Radar(u8),
}

/// The combined estimator of Figure 4.2.
#[derive(Debug, Clone)]
pub struct Estimator {
    ekf: EgoEkf,
    map: MapBuilder,
    tracker: Tracker,
    /// Every enabled radar, in the order of [`SensorFrame::radar_scan`].
    radars: [Option<RadarModel>; NUM_RADARS],
    frame: LocalFrame,
    rr_moving_mps: f64,
    /// [`TrackerParams::standing_to_map_s`](config::estimator::TrackerParams).
    standing_to_map_s: f64,
    /// A standing track's speed bound: the map's `static_speed_max_mps`.
    standing_speed_max_mps: f64,
    non_finite: u32,
    radar_overflow: u32,
    events: [(u64, Kind); MAX_EVENTS],
    handover: [CandidateFit; MAX_MAP_CANDIDATES],
    dets: [Option<GlobalDetection>; MAX_RADAR_DETECTIONS],
    odets: [Option<GlobalDetection>; MAX_RADAR_DETECTIONS],
    /// The scan's map association ([`MapBuilder::associate`]).
    map_choice: [Option<(usize, f64)>; MAX_RADAR_DETECTIONS],
    odom: Odometry,
}

/// The tracker's frame: the ego pose integrated from the filtered speed and yaw rate only
/// (no GPS corrections), started at the first scan's EKF pose. Over the seconds a track
/// lives it is smooth (gyro-bias drift of mrad), whereas the GPS-corrected pose moves by its
/// corrections (heading ~0.01 rad, i.e. 0.5 m at 50 m, in a few scans), which a track in the
/// global frame would read as obstacle motion. Tracks are estimated in this frame and
/// published in the global one with the current odometry → global transform.
#[derive(Debug, Clone, Copy, Default)]
struct Odometry {
    started: bool,
    t_s: f64,
    x: f64,
    y: f64,
    psi: f64,
    // Speed and yaw rate at the previous scan (the step integrates their mean: the truck
    // accelerates between scans, and the end value alone would bias the frame by
    // `a dt² / 2` per scan).
    v: f64,
    w: f64,
}

fn pose_finite(f: &SensorFrame) -> bool {
    f.gps.lat_deg.is_finite() && f.gps.lon_deg.is_finite() && f.gps.heading_rad.is_finite()
}

impl Estimator {
    /// Builds the EKF, the map and the tracker.
    ///
    /// # Memory allocation
    /// None: every buffer is a fixed array inside the value (about 46 kB; box it if it must
    /// not live on the stack).
    pub fn new(setup: &EstimatorSetup) -> Result<Self, InitError> {
        let p = &setup.params;
        let ekf = EgoEkf::new(&p.ekf, &setup.sensors, &setup.start).map_err(InitError::Ekf)?;
        let map = MapBuilder::new(
            &p.map,
            p.tracker.confirm_hits,
            p.tracker.moving_speed_min_mps,
        )
        .map_err(InitError::Map)?;
        let tracker = Tracker::new(&p.tracker).map_err(InitError::Tracker)?;
        let radars = setup
            .sensors
            .radars()
            .map(|r| r.enabled.then(|| RadarModel::from_params(r)));
        for r in radars.iter().flatten() {
            if !(r.mount_x_m.is_finite()
                && r.mount_yaw_rad.is_finite()
                && r.range_m.is_finite()
                && r.fov_rad.is_finite())
            {
                return Err(InitError::Radar);
            }
        }
        Ok(Self {
            ekf,
            map,
            tracker,
            radars,
            frame: setup.frame,
            rr_moving_mps: p.map.range_rate_moving_mps,
            standing_to_map_s: p.tracker.standing_to_map_s,
            standing_speed_max_mps: p.map.static_speed_max_mps,
            non_finite: 0,
            radar_overflow: 0,
            events: [(0, Kind::Gps); MAX_EVENTS],
            handover: [CandidateFit::default(); MAX_MAP_CANDIDATES],
            dets: [None; MAX_RADAR_DETECTIONS],
            odets: [None; MAX_RADAR_DETECTIONS],
            map_choice: [None; MAX_RADAR_DETECTIONS],
            odom: Odometry::default(),
        })
    }

    /// The ego EKF.
    pub fn ekf(&self) -> &EgoEkf {
        &self.ekf
    }

    /// The map generator.
    pub fn map(&self) -> &MapBuilder {
        &self.map
    }

    /// The tracker.
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    /// One control tick: fuse every sample of `frame` in time order, write `out`.
    /// Allocation-free and panic-free on any input.
    pub fn step(&mut self, frame: &SensorFrame, out: &mut EstimatorOutput) -> EstimatorStatus {
        // Collect the samples and sort by time (insertion sort on a fixed array; ties keep the
        // order rate sensors → GPS → radar).
        let mut n = 0;
        for (i, s) in frame.imu().iter().enumerate() {
            if s.yaw_rate_radps.is_finite()
                && s.accel_long_mps2.is_finite()
                && s.accel_lat_mps2.is_finite()
            {
                self.events[n] = (s.t_ns, Kind::Imu(i as u8));
                n += 1;
            } else {
                self.non_finite += 1;
            }
        }
        for (i, s) in frame.wheel().iter().enumerate() {
            if s.speed_mps.is_finite() {
                self.events[n] = (s.t_ns, Kind::Wheel(i as u8));
                n += 1;
            } else {
                self.non_finite += 1;
            }
        }
        if frame.gps.valid {
            if pose_finite(frame) {
                self.events[n] = (frame.gps.t_ns, Kind::Gps);
                n += 1;
            } else {
                self.non_finite += 1;
            }
        }
        for i in 0..NUM_RADARS {
            let scan = frame.radar_scan(i);
            if scan.valid && self.radars[i].is_some() {
                self.events[n] = (scan.t_ns, Kind::Radar(i as u8));
                n += 1;
            }
        }
        for i in 1..n {
            let mut j = i;
            while j > 0 && self.events[j - 1].0 > self.events[j].0 {
                self.events.swap(j - 1, j);
                j -= 1;
            }
        }
        for k in 0..n {
            let (t, kind) = self.events[k];
            match kind {
                Kind::Imu(i) => {
                    let w = frame.imu[i as usize].yaw_rate_radps;
                    self.ekf.update_yaw_rate(t, w);
                }
                Kind::Wheel(i) => {
                    let v = frame.wheel[i as usize].speed_mps;
                    self.ekf.update_speed(t, v);
                }
                Kind::Gps => {
                    let (x, y) = self.frame.to_local(frame.gps.lat_deg, frame.gps.lon_deg);
                    if x.is_finite() && y.is_finite() {
                        let _: UpdateOutcome = self.ekf.update_gps(t, x, y, frame.gps.heading_rad);
                    } else {
                        self.non_finite += 1;
                    }
                }
                Kind::Radar(i) => {
                    if let Some(model) = self.radars[i as usize] {
                        self.radar_scan(frame.radar_scan(i as usize), model, t);
                    }
                }
            }
        }
        self.ekf.predict_to(frame.header.sim_time_ns);
        let t_k = frame.header.sim_time_ns as f64 * 1e-9;
        out.ego = self.ekf.estimate();
        self.map.snapshot(&mut out.map);
        self.tracker.snapshot(t_k, &mut out.tracks);
        out.counters = self.counters();
        if !self.ekf.is_initialised() {
            EstimatorStatus::NotInitialised
        } else {
            match self.ekf.last_gps_accept_ns() {
                Some(tg)
                    if frame.header.sim_time_ns.saturating_sub(tg) as f64 * 1e-9 <= GPS_STALE_S =>
                {
                    EstimatorStatus::Ok
                }
                _ => EstimatorStatus::DeadReckoning,
            }
        }
    }

    /// One scan of one radar (`model` is that radar's geometry and noise).
    fn radar_scan(&mut self, scan: &RadarScan, model: RadarModel, t_ns: u64) {
        self.radar_overflow = self.radar_overflow.saturating_add(scan.overflow.min(1));
        if !self.ekf.is_initialised() {
            return;
        }
        self.ekf.predict_to(t_ns);
        let st = self.ekf.state();
        let ego = EgoAtScan {
            x: st[ekf::IX],
            y: st[ekf::IY],
            psi: st[ekf::IPSI],
            v: st[ekf::IV],
            w: st[ekf::IV] * st[ekf::IC],
            cov: self.ekf.pose_covariance(),
            speed_var: self.ekf.speed_variance(),
        };
        let t_s = t_ns as f64 * 1e-9;
        // Odometry frame of the tracker (see `Odometry`).
        let od = &mut self.odom;
        if !(od.started && od.x.is_finite() && od.y.is_finite() && od.psi.is_finite()) {
            *od = Odometry {
                started: true,
                t_s,
                x: ego.x,
                y: ego.y,
                psi: ego.psi,
                v: ego.v,
                w: ego.w,
            };
        } else {
            let dt = (t_s - od.t_s).clamp(0.0, 1.0);
            let (v, w) = (0.5 * (od.v + ego.v), 0.5 * (od.w + ego.w));
            let pm = od.psi + 0.5 * w * dt;
            od.x += v * pm.cos() * dt;
            od.y += v * pm.sin() * dt;
            od.psi = ipc_types::geometry::wrap_angle(od.psi + w * dt);
            od.t_s = t_s;
            od.v = ego.v;
            od.w = ego.w;
        }
        let ego_o = EgoAtScan {
            x: od.x,
            y: od.y,
            psi: od.psi,
            cov: nalgebra::Matrix3::zeros(),
            ..ego
        };
        // Odometry → global: p_g = R(δψ) p_o + t.
        let dpsi = ipc_types::geometry::wrap_angle(ego.psi - od.psi);
        let (sd, cd) = dpsi.sin_cos();
        let tx = ego.x - (cd * od.x - sd * od.y);
        let ty = ego.y - (sd * od.x + cd * od.y);
        self.tracker.set_frame(dpsi, tx, ty);
        self.tracker.begin_scan(t_s);
        let dets = scan.detections();
        for ((slot, oslot), d) in self
            .dets
            .iter_mut()
            .zip(self.odets.iter_mut())
            .zip(dets.iter())
        {
            *slot = radar::to_global(&ego, &model, d, t_s, self.rr_moving_mps);
            *oslot = radar::to_global(&ego_o, &model, d, t_s, self.rr_moving_mps);
            if slot.is_none() || oslot.is_none() {
                *slot = None;
                self.non_finite += 1;
            }
        }
        let n = dets.len();
        self.map
            .associate(&self.dets[..n], &mut self.map_choice[..n]);
        for i in 0..n {
            let (Some(g), Some(go)) = (self.dets[i], self.odets[i]) else {
                continue;
            };
            let tr = self.tracker.gate(&go);
            let mp = self.map_choice[i];
            match (tr, mp) {
                (Some((ti, td)), Some((_, md))) if td < md => self.tracker.update(ti, &go),
                (Some((ti, _)), None) => self.tracker.update(ti, &go),
                (_, Some((mi, _))) => self.map.absorb_with(mi, &g, &go),
                (None, None) => self.map.add_to_candidates_with(&g, &go),
            }
        }
        self.map.set_ego(ego.x, ego.y, ego.v);
        let handed = self.map.end_scan(t_s, &mut self.handover);
        for k in 0..handed {
            // The candidate's own fit is global; the tracker works in the odometry frame.
            let mut f = self.handover[k];
            let (x, y) = (f.x - tx, f.y - ty);
            f.x = cd * x + sd * y;
            f.y = -sd * x + cd * y;
            let (vx, vy) = (f.vx, f.vy);
            f.vx = cd * vx + sd * vy;
            f.vy = -sd * vx + cd * vy;
            self.tracker.spawn(&f);
        }
        self.tracker.end_scan(t_s, &ego_o, &model);
        // A track that stands still after `standing_to_map_s` is a static object the motion
        // test sent to the tracker by mistake: the planner must see it, so it goes to the map.
        while let Some(st) =
            self.tracker
                .take_standing(t_s, self.standing_to_map_s, self.standing_speed_max_mps)
        {
            self.map
                .enter_standing(st.x, st.y, &st.cov, st.radius, st.updates);
        }
    }

    /// Counters since construction.
    pub fn counters(&self) -> EstimatorCounters {
        let e = self.ekf.counters();
        let m = self.map.counters();
        let t = self.tracker.counters();
        EstimatorCounters {
            rejected_non_finite: self.non_finite,
            rejected_gps: e.gps_rejected,
            gps_reinits: e.gps_reinits,
            rejected_speed: e.speed_rejected,
            rejected_yaw_rate: e.yaw_rate_rejected,
            out_of_order: e.out_of_order,
            numerical: e.numerical + t.numerical,
            map_overflow: m.map_overflow,
            candidate_overflow: m.candidate_overflow,
            map_merges: m.merged,
            candidates_expired: m.candidates_expired,
            track_overflow: t.overflow,
            tracks_born: t.born,
            tracks_deleted: t.deleted,
            tracks_reacquired: t.reacquired,
            radar_overflow: self.radar_overflow,
        }
    }
}

/// Where a new item goes in a list of live items kept in slot order, each item holding (`slot`)
/// the slot it would have in a fixed array where a new item takes the lowest free slot: the
/// first position whose item's slot is not its position (or the end). It is also the lowest
/// free slot, so inserting there with that slot keeps the list in slot order. The map's
/// candidates and the tracker's tracks are kept so, because the order they are visited in
/// shows in the messages.
fn lowest_free_slot<T>(items: &[T], slot: impl Fn(&T) -> usize) -> usize {
    items
        .iter()
        .enumerate()
        .position(|(k, t)| slot(t) != k)
        .unwrap_or(items.len())
}

#[cfg(test)]
mod slot_order_tests {
    use super::lowest_free_slot;

    #[test]
    fn a_new_item_takes_the_lowest_free_slot_in_slot_order() {
        let slot = |s: &usize| *s;
        assert_eq!(lowest_free_slot(&[], slot), 0);
        assert_eq!(lowest_free_slot(&[0, 1, 2], slot), 3);
        // Slot 1 was freed: the new item goes between 0 and 2, as in a fixed array.
        assert_eq!(lowest_free_slot(&[0, 2, 3], slot), 1);
        assert_eq!(lowest_free_slot(&[1, 2], slot), 0);
        assert_eq!(lowest_free_slot(&[0, 1, 4], slot), 2);
    }
}

#[cfg(test)]
pub(crate) mod tests_support {
    /// The compiled-in default parameters.
    pub fn defaults() -> config::Params {
        super::testsim::default_params()
    }
}
