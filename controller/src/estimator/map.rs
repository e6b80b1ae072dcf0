//! Map generation (4.1.2): static obstacles placed on a global map from radar detections.
//!
//! 4.1.2 places each reported obstacle on the global map with the estimated ego pose and
//! compares it with the existing map "to check if the obstacle already exists". Here:
//! - **association**: a detection (already global, see [`super::radar`]) belongs to a mapped
//!   obstacle when its squared Mahalanobis distance (detection covariance plus a floor
//!   [`MAP_CENTRE_STD_FLOOR_M`] for the obstacle's own uncertainty) is under the χ² gate and the
//!   centre distance under `gate_max_m`, or when it lies deep inside the obstacle (closer than
//!   half its radius, for large obstacles seen from changing aspects), and the radii agree;
//! - **confirmation**: an unassociated detection starts a *candidate* (the tentative stage,
//!   fixed list of [`MAX_MAP_CANDIDATES`]); a candidate enters the map only after
//!   `confirm_hits` detections spread over `confirm_min_age_s`, when neither its range rates nor
//!   a least-squares fit of its positions say it moves. Clutter never repeats in place and
//!   times out. *Urgent confirmation*: a candidate the truck would reach within
//!   `urgent_time_s` at its current speed ([`MapBuilder::set_ego`]) enters after
//!   `urgent_confirm_hits` detections if none of its range rates says it moves (an obstacle
//!   appearing close ahead cannot wait for the age that resolves a slow mover at 70 m). A
//!   candidate that moves is handed to the tracker instead ([`CandidateFit`]), after
//!   `tracker.confirm_hits` detections, or after `urgent_track_hits` when it is within the same
//!   urgent reach (its track is then confirmed at once: issue 15, a mover appearing 7 m beside
//!   a truck at 6 m/s);
//! - **refinement**: a mapped centre is the running average of its detections weighted by
//!   their inverse covariance trace, the radius the running average of the reported radii;
//! - **version**: the published [`MapSnapshot`] keeps each obstacle's values as they were when
//!   last published; they (and the version) change only when a new obstacle enters or a refined
//!   centre / radius drifts more than `version_move_m` / `version_radius_m` from them; at each
//!   new version every obstacle's published values catch up with its refinement. So the same
//!   version always means the same content, and the planner is not asked to replan on every
//!   small refinement;
//! - **one detection per object and scan**: the radar reports each object once per scan
//!   (an object list), so a mapped obstacle takes at most one detection of a scan, the closest
//!   one ([`MapBuilder::associate`]); a second one in its gate is another object;
//! - **no duplicates, and overlapping obstacles stay apart**: a confirmed candidate is a
//!   duplicate of a mapped obstacle when their centres are closer than half the sum of the
//!   radii (at least [`DUPLICATE_MIN_DISTANCE_M`]), their radii agree within the radius gate,
//!   and they were not both detected in [`CO_OBSERVED_MIN_SCANS`] of the same scans. Then it
//!   is merged, and the merged circle grows to contain both circles (a merge never shrinks
//!   the occupied area). A small circle nested in or overlapping a big one, or two circles
//!   across each other, are reported side by side in every scan: they enter as separate
//!   obstacles, so the map's union covers each of them. (Merging them, as the map once did,
//!   averaged their centres and radii: a 6 m circle with a 1.5 m one nested in it became one
//!   3.75 m circle, whose radius then failed both objects' radius gates, so every later
//!   candidate of either merged into it again.)
//!
//! Capacities are fixed ([`MAX_MAP_OBSTACLES`], [`MAX_MAP_CANDIDATES`]); a candidate that cannot
//! be entered because the map is full is counted once in `MapSnapshot::overflow`.

use super::lowest_free_slot;
use super::radar::GlobalDetection;
use config::estimator::MapParams;
use heapless::Vec as HVec;
use ipc_types::{MapObstacle, MapSnapshot, MAX_MAP_OBSTACLES, MAX_RADAR_DETECTIONS};
use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};

/// Candidates (tentative obstacles) the map generator keeps.
pub const MAX_MAP_CANDIDATES: usize = 32;
/// Positions a candidate remembers for its motion fit.
pub const CANDIDATE_HISTORY: usize = 16;
/// Floor of a mapped centre's σ in the association gate [m] (the pose error is correlated in
/// time, so averaging never makes a mapped centre better known than this).
pub const MAP_CENTRE_STD_FLOOR_M: f64 = 0.3;
/// Smallest centre distance under which a confirmed candidate is a duplicate of a mapped
/// obstacle [m].
pub const DUPLICATE_MIN_DISTANCE_M: f64 = 1.0;
/// χ² quantile (2 dof, 99.9 %) of the motion-fit significance test.
const MOTION_CHI2: f64 = 13.82;
/// Scans in which a candidate and a mapped obstacle both had a detection, from which on they
/// are two objects (the radar reports an object once per scan). Two, so that one clutter
/// detection beside a mapped obstacle does not make a duplicate.
pub const CO_OBSERVED_MIN_SCANS: usize = 2;
/// Association times a mapped obstacle remembers (compared with a candidate's).
const ENTRY_HISTORY: usize = CANDIDATE_HISTORY;
/// A mapped obstacle's motion fit is tested once it holds this many detections...
const ENTRY_MOTION_MIN_DETECTIONS: u32 = 20;
/// ...over at least this long [s] (a 0.3 m/s walker moves 0.6 m: several σ of the fit)...
const ENTRY_MOTION_MIN_S: f64 = 2.0;
/// ...and it leaves the map when its velocity is significant (χ², 2 dof) and above this
/// [m/s]. Below `static_speed_max_mps` on purpose: the candidate's short fit let a 0.3–0.5 m/s
/// walker in as static; the longer fit in the tracker's smooth frame resolves it.
const ENTRY_MOTION_MIN_SPEED_MPS: f64 = 0.2;

/// Information-weighted running average of centre detections: `Λ = Σ C_i⁻¹`, `η = Σ C_i⁻¹ z_i`,
/// mean `Λ⁻¹ η`. Each detection counts with its own covariance, so the precise range
/// direction of each view is used (views from different aspects combine).
#[derive(Debug, Clone, Copy, Default)]
struct Info {
    l: Matrix2<f64>,
    eta: Vector2<f64>,
}

impl Info {
    fn add(&mut self, x: f64, y: f64, cov: &Matrix2<f64>) {
        // Floor the covariance so one very close detection cannot dominate forever.
        let c = cov + Matrix2::identity() * 1e-4;
        if let Some(ci) = c.try_inverse() {
            self.l += ci;
            self.eta += ci * Vector2::new(x, y);
        }
    }
    fn merge(&mut self, o: &Info) {
        self.l += o.l;
        self.eta += o.eta;
    }
    fn mean(&self) -> (f64, f64) {
        match self.l.try_inverse() {
            Some(li) => {
                let m = li * self.eta;
                (m.x, m.y)
            }
            None => (0.0, 0.0),
        }
    }
}

/// A least-squares motion fit of a candidate's positions: state at `t_s`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CandidateFit {
    /// Time of the fitted position (the last detection) [s].
    pub t_s: f64,
    /// Fitted X [m].
    pub x: f64,
    /// Fitted Y [m].
    pub y: f64,
    /// Fitted velocity X [m/s].
    pub vx: f64,
    /// Fitted velocity Y [m/s].
    pub vy: f64,
    /// Variance of the fitted position per axis [m²].
    pub pos_var: f64,
    /// Variance of the fitted velocity per axis [(m/s)²].
    pub vel_var: f64,
    /// Mean radius [m].
    pub radius: f64,
    /// Detections used.
    pub n: u32,
    /// Time of the candidate's first detection [s] (start of the object's observation).
    pub first_t_s: f64,
    /// Weighted least-squares constant-velocity fit over every detection of the candidate (in
    /// the tracker's frame, see [`MapBuilder::add_to_candidates_with`]),
    /// positions with their full covariances and range rates (see [`VelocityLs`]): state
    /// `[X, Y, Ẋ, Ẏ]` at `t_s` and its covariance. `None` when it was not determined.
    pub ls: Option<(Vector4<f64>, Matrix4<f64>)>,
    /// Handed over early (`urgent_track_hits`): a moving candidate within the truck's urgent
    /// reach; the tracker confirms its track at once.
    pub urgent: bool,
}

/// Information-form (weighted least-squares) constant-velocity fit `θ = [X, Y, Ẋ, Ẏ]` at a
/// reference time `t0`: a centre detection at `t` is `z = [X + Ẋ(t−t0), Y + Ẏ(t−t0)]` with
/// its covariance `C`, a range rate is `ṙ + u·v_radar = u·[Ẋ, Ẏ]` (linear in the velocity for
/// the line of sight `u`) with variance `σ²_ṙ`. `Λ = Σ Hᵀ R⁻¹ H`, `η = Σ Hᵀ R⁻¹ z`, `θ = Λ⁻¹ η`:
/// the Kalman filter of (3.12) without process noise from a diffuse prior, so its covariance
/// `Λ⁻¹` is consistent and the tracker can start from it.
#[derive(Debug, Clone, Copy, Default)]
struct VelocityLs {
    t0: f64,
    l: Matrix4<f64>,
    eta: Vector4<f64>,
}

impl VelocityLs {
    fn add(&mut self, g: &GlobalDetection) {
        let dt = g.t_s - self.t0;
        let Some(ci) = g.cov_sensor.try_inverse() else {
            return;
        };
        // H = [I₂, dt·I₂]; Hᵀ C⁻¹ H and Hᵀ C⁻¹ z.
        let z = Vector2::new(g.x, g.y);
        let ciz = ci * z;
        for (bi, fi) in [(0usize, 1.0), (2usize, dt)] {
            for (bj, fj) in [(0usize, 1.0), (2usize, dt)] {
                for i in 0..2 {
                    for j in 0..2 {
                        self.l[(bi + i, bj + j)] += fi * fj * ci[(i, j)];
                    }
                }
            }
            self.eta[bi] += fi * ciz[0];
            self.eta[bi + 1] += fi * ciz[1];
        }
        let (_, ux, uy) = g.predicted_range_rate(g.x, g.y, 0.0, 0.0);
        if g.range_rate_var > 0.0 && g.range_rate.is_finite() {
            let w = 1.0 / g.range_rate_var;
            let zr = g.range_rate + ux * g.radar_vx + uy * g.radar_vy;
            let u = [ux, uy];
            for i in 0..2 {
                for j in 0..2 {
                    self.l[(2 + i, 2 + j)] += w * u[i] * u[j];
                }
                self.eta[2 + i] += w * u[i] * zr;
            }
        }
    }

    /// The fit moved to time `t`, with its covariance.
    fn at(&self, t: f64) -> Option<(Vector4<f64>, Matrix4<f64>)> {
        let p0 = self.l.try_inverse()?;
        let th = p0 * self.eta;
        let dt = t - self.t0;
        let mut f = Matrix4::identity();
        f[(0, 2)] = dt;
        f[(1, 3)] = dt;
        let x = f * th;
        let mut p = f * p0 * f.transpose();
        p = 0.5 * (p + p.transpose());
        let ok = x.iter().all(|v| v.is_finite())
            && p.iter().all(|v| v.is_finite())
            && (0..4).all(|i| p[(i, i)] > 0.0);
        ok.then_some((x, p))
    }
}

impl CandidateFit {
    /// Fitted speed [m/s].
    pub fn speed(&self) -> f64 {
        self.vx.hypot(self.vy)
    }
    /// True when the fitted velocity is significantly different from zero (χ², 2 dof).
    pub fn significant(&self) -> bool {
        self.vel_var > 0.0 && (self.vx * self.vx + self.vy * self.vy) / self.vel_var > MOTION_CHI2
    }
}

/// Whether a candidate's fitted velocity is significantly different from zero, and its
/// speed. From the weighted least squares ([`CandidateFit::ls`]) when it is determined: its
/// velocity covariance is the full 2×2 one (cross-range σ from the bearing noise, radial σ
/// from the range rates), so `vᵀ P_v⁻¹ v > χ²` tests the motion in both directions with the
/// right spread. The position-only fit's isotropic variance (the mean of the radial and
/// cross-range variances) made a static obstacle 55 m away look moving at 0.5–1 m/s after
/// its 16 detections (cross-range velocity σ 0.6 m/s) and sent it to the tracker instead of
/// the map.
fn motion_test(fit: &CandidateFit, ls: Option<&(Vector4<f64>, Matrix4<f64>)>) -> (bool, f64) {
    let Some((x, p)) = ls else {
        return (fit.significant(), fit.speed());
    };
    let v = Vector2::new(x[2], x[3]);
    let pv = p.fixed_view::<2, 2>(2, 2).into_owned();
    let d2 = pv
        .try_inverse()
        .map_or(0.0, |pi| (v.transpose() * pi * v)[(0, 0)]);
    (d2.is_finite() && d2 > MOTION_CHI2, v.norm())
}

#[derive(Debug, Clone, Copy, Default)]
struct Candidate {
    // The slot it would hold in a fixed array of [`MAX_MAP_CANDIDATES`] slots where a new
    // candidate takes the lowest free one, which is what [`MapBuilder::candidates`] is ordered
    // by (see there).
    slot: usize,
    overflowed: bool,
    first_t: f64,
    last_t: f64,
    hits: u32,
    moving_votes: u32,
    // Ring of (t, x, y, var) for the motion fit.
    hist: [[f64; 4]; CANDIDATE_HISTORY],
    head: usize,
    len: usize,
    radius_sum: f64,
    fit: CandidateFit,
    // Weighted centre if static.
    info: Info,
    // Constant-velocity least squares over every detection (handed to the tracker).
    ls: VelocityLs,
}

impl Candidate {
    fn start(slot: usize, g: &GlobalDetection, g_track: &GlobalDetection) -> Self {
        let mut c = Candidate {
            slot,
            first_t: g.t_s,
            ls: VelocityLs {
                t0: g.t_s,
                ..Default::default()
            },
            ..Default::default()
        };
        c.add(g, g_track);
        c
    }

    fn add(&mut self, g: &GlobalDetection, g_track: &GlobalDetection) {
        self.last_t = g.t_s;
        self.hits += 1;
        if g.moving {
            self.moving_votes += 1;
        }
        let var = 0.5 * (g.cov[(0, 0)] + g.cov[(1, 1)]);
        self.hist[self.head] = [g.t_s, g.x, g.y, var];
        self.head = (self.head + 1) % CANDIDATE_HISTORY;
        self.len = (self.len + 1).min(CANDIDATE_HISTORY);
        self.radius_sum += g.radius;
        self.info.add(g.x, g.y, &g.cov);
        self.ls.add(g_track);
        self.refit();
    }

    fn refit(&mut self) {
        let n = self.len;
        let mut tm = 0.0;
        let mut xm = 0.0;
        let mut ym = 0.0;
        let mut vm = 0.0;
        for h in &self.hist[..n] {
            tm += h[0];
            xm += h[1];
            ym += h[2];
            vm += h[3];
        }
        let nf = n as f64;
        tm /= nf;
        xm /= nf;
        ym /= nf;
        vm /= nf;
        let mut stt = 0.0;
        let mut stx = 0.0;
        let mut sty = 0.0;
        for h in &self.hist[..n] {
            let dt = h[0] - tm;
            stt += dt * dt;
            stx += dt * (h[1] - xm);
            sty += dt * (h[2] - ym);
        }
        let (vx, vy, vel_var) = if n >= 3 && stt > 1e-9 {
            (stx / stt, sty / stt, vm / stt)
        } else {
            (0.0, 0.0, f64::INFINITY)
        };
        let dl = self.last_t - tm;
        self.fit = CandidateFit {
            t_s: self.last_t,
            x: xm + vx * dl,
            y: ym + vy * dl,
            vx,
            vy,
            pos_var: if stt > 1e-9 {
                vm * (1.0 / nf + dl * dl / stt)
            } else {
                vm / nf
            },
            vel_var,
            radius: self.radius_sum / self.hits as f64,
            n: n as u32,
            first_t_s: self.first_t,
            ls: None,
            urgent: false,
        };
    }

    fn predicted(&self, t: f64) -> (f64, f64) {
        let dt = t - self.fit.t_s;
        (self.fit.x + self.fit.vx * dt, self.fit.y + self.fit.vy * dt)
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Entry {
    // Refined.
    info: Info,
    radius_sum: f64,
    hits: u32,
    // Cached `info.mean()` and mean reported radius (the gate reads them for every detection).
    cx: f64,
    cy: f64,
    r: f64,
    // Margin added to `r` so that the circle still contains every circle merged into it
    // ([`Entry::merge`]); 0 for an obstacle that was never merged.
    cover: f64,
    // Scan times of the last [`ENTRY_HISTORY`] associated detections (ring; NaN = empty): a
    // candidate detected in the same scans is another object.
    seen: [f64; ENTRY_HISTORY],
    seen_head: usize,
    // Constant-velocity least squares over the detections absorbed since the obstacle was
    // mapped, in the tracker's (odometry) frame, with their count, the first one's time and the
    // last one's global centre: an obstacle that walks on after it was mapped as static (a
    // walking-pace crosser, whose range rate is that of a static object) shows in it.
    motion: VelocityLs,
    motion_n: u32,
    motion_first_t: f64,
    last_det: (f64, f64, f64),
    // Published.
    published: MapObstacle,
}

impl Entry {
    fn new(info: &Info, radius_sum: f64, hits: u32, times: &[f64], id: u32) -> Self {
        let mut e = Entry {
            info: *info,
            radius_sum,
            hits,
            seen: [f64::NAN; ENTRY_HISTORY],
            ..Default::default()
        };
        e.refresh();
        for &t in times {
            e.saw(t);
        }
        e.published = MapObstacle {
            x: e.cx,
            y: e.cy,
            radius: e.r,
            id,
            hits,
        };
        e
    }
    fn centre(&self) -> (f64, f64) {
        (self.cx, self.cy)
    }
    /// Radius of the mapped circle: the mean reported radius plus the merge margin.
    fn radius(&self) -> f64 {
        self.r + self.cover
    }
    fn refresh(&mut self) {
        (self.cx, self.cy) = self.info.mean();
        self.r = self.radius_sum / self.hits.max(1) as f64;
    }
    fn saw(&mut self, t: f64) {
        self.seen[self.seen_head] = t;
        self.seen_head = (self.seen_head + 1) % ENTRY_HISTORY;
    }
    /// True when the last associated detection came from the scan at `t`.
    fn seen_at(&self, t: f64) -> bool {
        self.seen[(self.seen_head + ENTRY_HISTORY - 1) % ENTRY_HISTORY] == t
    }
    /// Scans of `times` in which this obstacle had a detection too.
    fn co_observed(&self, times: &[f64]) -> usize {
        times.iter().filter(|t| self.seen.contains(t)).count()
    }
    /// Refines with one detection.
    fn absorb(&mut self, info: &Info, radius: f64, t: f64) {
        self.info.merge(info);
        self.radius_sum += radius;
        self.hits += 1;
        self.refresh();
        self.saw(t);
    }
    /// Adds one detection (global `g`, tracker-frame `g_track`) to the motion fit.
    fn observe_motion(&mut self, g: &GlobalDetection, g_track: &GlobalDetection) {
        if self.motion_n == 0 {
            self.motion = VelocityLs {
                t0: g_track.t_s,
                ..Default::default()
            };
            self.motion_first_t = g.t_s;
        }
        self.motion.add(g_track);
        self.motion_n += 1;
        self.last_det = (g.t_s, g.x, g.y);
    }
    /// The motion fit as a tracker hand-over, when the obstacle has been seen long enough and
    /// moves: its velocity significant (χ², 2 dof) and faster than `v_static`.
    fn walked_away(&self, v_static: f64) -> Option<CandidateFit> {
        let (t, x, y) = self.last_det;
        if self.motion_n < ENTRY_MOTION_MIN_DETECTIONS
            || t - self.motion_first_t < ENTRY_MOTION_MIN_S
        {
            return None;
        }
        let (th, p) = self.motion.at(t)?;
        let fit = CandidateFit {
            t_s: t,
            x,
            y,
            vx: th[2],
            vy: th[3],
            pos_var: 0.5 * (p[(0, 0)] + p[(1, 1)]),
            vel_var: 0.5 * (p[(2, 2)] + p[(3, 3)]),
            radius: self.r,
            n: self.motion_n,
            first_t_s: self.motion_first_t,
            ls: Some((th, p)),
            urgent: false,
        };
        let (significant, speed) = motion_test(&fit, fit.ls.as_ref());
        (significant && speed > v_static).then_some(fit)
    }
    /// Merges a duplicate observed as `info` (`n` detections, mean radius `radius`): the
    /// centre and radius estimates pool both, and the mapped circle grows (`cover`) until it
    /// contains both the circle it was and the duplicate's, so a merge never uncovers
    /// anything either of them covered.
    fn merge(&mut self, info: &Info, radius: f64, n: u32) {
        let (ox, oy, or) = (self.cx, self.cy, self.radius());
        let (dx, dy) = info.mean();
        self.info.merge(info);
        self.radius_sum += radius * n as f64;
        self.hits += n;
        self.refresh();
        let need = ((self.cx - ox).hypot(self.cy - oy) + or)
            .max((self.cx - dx).hypot(self.cy - dy) + radius);
        self.cover = (need - self.r).max(0.0);
    }
}

/// What a scan did to the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MapCounters {
    /// Detections associated with a mapped obstacle.
    pub associated: u32,
    /// Obstacles entered.
    pub entered: u32,
    /// Candidates merged into an existing obstacle instead of entering as a duplicate.
    pub merged: u32,
    /// Candidates dropped after their timeout (clutter).
    pub candidates_expired: u32,
    /// Detections that found no free candidate slot.
    pub candidate_overflow: u32,
    /// Candidates handed to the tracker.
    pub to_tracker: u32,
    /// Confirmed candidates that did not fit into the map (also `MapSnapshot::overflow`).
    pub map_overflow: u32,
    /// Standing tracks the tracker handed back ([`MapBuilder::enter_standing`]).
    pub from_tracker: u32,
    /// Mapped obstacles whose motion fit showed them moving, handed to the tracker.
    pub unmapped_moving: u32,
}

/// The map generator.
#[derive(Debug, Clone)]
pub struct MapBuilder {
    p: MapParams,
    track_confirm_hits: u32,
    moving_speed_min_mps: f64,
    /// Mapped obstacles in the order they entered (an index into it is what
    /// [`MapBuilder::gate`] returns; one that walks away shifts the later ones up).
    entries: HVec<Entry, MAX_MAP_OBSTACLES>,
    /// Live candidates in slot order (`Candidate::slot`; a new one takes the lowest free
    /// slot). The order they are visited in decides ties in the gate and the order of their
    /// hand-overs and entries (so the obstacle ids and the tracks' order in the messages), and
    /// is kept as it was when the candidates lived in a fixed array of slots.
    candidates: HVec<Candidate, MAX_MAP_CANDIDATES>,
    version: u32,
    next_id: u32,
    counters: MapCounters,
    /// Ego position and speed at the scan ([`MapBuilder::set_ego`]), for urgent confirmation.
    ego: (f64, f64, f64),
}

/// Why [`MapBuilder::new`] refused its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapInitError {
    /// A gate or threshold is not a positive finite number.
    BadParams,
}

impl MapBuilder {
    /// An empty map. `track_confirm_hits` / `moving_speed_min_mps` come from the tracker
    /// parameters (when a moving candidate is handed over).
    ///
    /// # Memory allocation
    /// None (heapless vectors inside the value, about 30 kB).
    pub fn new(
        p: &MapParams,
        track_confirm_hits: u32,
        moving_speed_min_mps: f64,
    ) -> Result<Self, MapInitError> {
        let pos = [
            p.gate_chi2,
            p.gate_max_m,
            p.candidate_gate_m,
            p.radius_gate_m,
            p.version_move_m,
            p.version_radius_m,
            p.static_speed_max_mps,
            p.range_rate_moving_mps,
            p.candidate_timeout_s,
            moving_speed_min_mps,
        ];
        let ok = pos.iter().all(|v| v.is_finite() && *v > 0.0)
            && p.confirm_min_age_s.is_finite()
            && p.confirm_min_age_s >= 0.0;
        if !ok {
            return Err(MapInitError::BadParams);
        }
        Ok(Self {
            p: p.clone(),
            track_confirm_hits: track_confirm_hits.max(2),
            moving_speed_min_mps,
            entries: HVec::new(),
            candidates: HVec::new(),
            version: 0,
            next_id: 1,
            counters: MapCounters::default(),
            ego: (0.0, 0.0, 0.0),
        })
    }

    /// The ego position [m] and speed [m/s] of the scan about to end: a static-looking
    /// candidate the truck reaches within `urgent_time_s` is confirmed after
    /// `urgent_confirm_hits` detections. Never set (or speed 0): no urgent confirmation.
    pub fn set_ego(&mut self, x: f64, y: f64, speed: f64) {
        self.ego = if x.is_finite() && y.is_finite() && speed.is_finite() {
            (x, y, speed.abs())
        } else {
            (0.0, 0.0, 0.0)
        };
    }

    /// Map version (starts at 0, the empty map).
    pub fn version(&self) -> u32 {
        self.version
    }

    /// Counters since construction.
    pub fn counters(&self) -> MapCounters {
        self.counters
    }

    /// Mapped obstacles.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True when nothing is mapped.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Refined (unpublished) centre and radius of mapped obstacle `i`.
    pub fn refined(&self, i: usize) -> Option<(f64, f64, f64)> {
        self.entries.get(i).map(|e| {
            let (x, y) = e.centre();
            (x, y, e.radius())
        })
    }

    /// Active candidates.
    pub fn candidate_count(&self) -> usize {
        self.candidates.len()
    }

    /// Calls `f(x, y, radius)` for every candidate that looks static (no moving range
    /// rate vote) and has at least `min_hits` detections: what the radar has seen but the map
    /// has not confirmed yet (the safety supervisor treats these as obstacles). Allocates
    /// nothing.
    pub fn for_each_static_candidate(&self, min_hits: u32, mut f: impl FnMut(f64, f64, f64)) {
        for c in &self.candidates {
            if c.moving_votes == 0 && c.hits >= min_hits.max(1) {
                let (x, y) = c.info.mean();
                f(x, y, c.radius_sum / c.hits as f64);
            }
        }
    }

    /// The best mapped obstacle for `g` among those without a detection from `g`'s scan yet
    /// (the radar reports each object once per scan, so a second detection in the same scan
    /// is another object): `(index, squared Mahalanobis distance)`.
    pub fn gate(&self, g: &GlobalDetection) -> Option<(usize, f64)> {
        self.gate_except(g, |i| self.entries[i].seen_at(g.t_s))
    }

    /// Associates a whole scan: `out[i]` is the mapped obstacle for `dets[i]` (`None` for a
    /// missing or moving detection, or none in the gate). Each obstacle takes at most one
    /// detection, the one closest to it (squared Mahalanobis distance, ties to the earlier
    /// detection); the others try their next best. A small circle nested in a big one of a
    /// similar size passes the big one's gate, and the first-come order (nearest range
    /// first) would give it the big one's entry.
    ///
    /// At most `dets.len()` rounds of `dets.len()` gates; no allocation.
    pub fn associate(&self, dets: &[Option<GlobalDetection>], out: &mut [Option<(usize, f64)>]) {
        let n = dets.len().min(out.len()).min(MAX_RADAR_DETECTIONS);
        let mut taken = [false; MAX_MAP_OBSTACLES];
        let mut done = [false; MAX_RADAR_DETECTIONS];
        for o in out[..n].iter_mut() {
            *o = None;
        }
        loop {
            // (detection, d²) claiming each obstacle this round.
            let mut claim: [Option<(usize, f64)>; MAX_MAP_OBSTACLES] = [None; MAX_MAP_OBSTACLES];
            let mut any = false;
            for i in 0..n {
                if done[i] {
                    continue;
                }
                let Some(g) = dets[i].filter(|g| !g.moving) else {
                    done[i] = true;
                    continue;
                };
                match self.gate_except(&g, |k| taken[k] || self.entries[k].seen_at(g.t_s)) {
                    None => done[i] = true,
                    Some((k, d2)) => {
                        if claim[k].is_none_or(|(_, b)| d2 < b) {
                            claim[k] = Some((i, d2));
                            any = true;
                        }
                    }
                }
            }
            if !any {
                return;
            }
            for (k, c) in claim.iter().enumerate().take(self.entries.len()) {
                if let Some((i, d2)) = *c {
                    out[i] = Some((k, d2));
                    done[i] = true;
                    taken[k] = true;
                }
            }
        }
    }

    fn gate_except(
        &self,
        g: &GlobalDetection,
        skip: impl Fn(usize) -> bool,
    ) -> Option<(usize, f64)> {
        let floor = MAP_CENTRE_STD_FLOOR_M * MAP_CENTRE_STD_FLOOR_M;
        let mut best: Option<(usize, f64)> = None;
        // The same S for every mapped obstacle: the obstacle term is the fixed floor.
        let s = g.cov + Matrix2::new(floor, 0.0, 0.0, floor);
        let si = s.try_inverse()?;
        let (s00, s01, s11) = (si[(0, 0)], si[(0, 1)], si[(1, 1)]);
        let gate_max2 = self.p.gate_max_m * self.p.gate_max_m;
        for (i, e) in self.entries.iter().enumerate() {
            if skip(i) {
                continue;
            }
            let dx = g.x - e.cx;
            let dy = g.y - e.cy;
            let dist2 = dx * dx + dy * dy;
            let half = 0.5 * e.r.max(g.radius);
            // Cheap reject first: farther than both the hard cap and half the radius.
            if dist2 > gate_max2 && dist2 >= half * half {
                continue;
            }
            if (e.r - g.radius).abs() > self.p.radius_gate_m.max(0.25 * e.r) {
                continue;
            }
            let d2 = s00 * dx * dx + 2.0 * s01 * dx * dy + s11 * dy * dy;
            let inside = dist2 < half * half;
            let ok = inside || (d2 <= self.p.gate_chi2 && dist2 <= gate_max2);
            if ok && best.is_none_or(|(_, b)| d2 < b) {
                best = Some((i, d2));
            }
        }
        best
    }

    /// Refines mapped obstacle `i` with `g`; bumps the version when the published values are
    /// now off by more than the thresholds.
    pub fn absorb(&mut self, i: usize, g: &GlobalDetection) {
        if i >= self.entries.len() {
            return;
        }
        let mut info = Info::default();
        info.add(g.x, g.y, &g.cov);
        self.entries[i].absorb(&info, g.radius, g.t_s);
        self.counters.associated += 1;
        self.republish_if_moved(i);
    }

    /// [`Self::absorb`], and the detection in the tracker's frame (`g_track`) goes into the
    /// obstacle's motion fit, which [`Self::end_scan`] checks.
    pub fn absorb_with(&mut self, i: usize, g: &GlobalDetection, g_track: &GlobalDetection) {
        if i >= self.entries.len() {
            return;
        }
        self.entries[i].observe_motion(g, g_track);
        self.absorb(i, g);
    }

    fn republish_if_moved(&mut self, i: usize) {
        let e = &mut self.entries[i];
        let (x, y) = e.centre();
        let r = e.radius();
        let moved = (x - e.published.x).hypot(y - e.published.y) > self.p.version_move_m;
        let grew = (r - e.published.radius).abs() > self.p.version_radius_m;
        if moved || grew {
            self.bump_version();
        }
    }

    /// A new version: every obstacle's published values catch up with its refinement (the
    /// planner replans on this version anyway, so the extra accuracy costs no replan).
    fn bump_version(&mut self) {
        for e in self.entries.iter_mut() {
            e.published.x = e.cx;
            e.published.y = e.cy;
            e.published.radius = e.radius();
            e.published.hits = e.hits;
        }
        self.version = self.version.wrapping_add(1);
    }

    /// Enters a static obstacle that the tracker hands back ([`super::tracker::StandingTrack`]):
    /// merged into a mapped obstacle it duplicates ([`MapBuilder::duplicate_of`]; the
    /// track's detections went to the track, so only position and size can tell), else a new
    /// entry (a new version). Counted in
    /// `MapCounters::from_tracker`; a full map counts an overflow.
    pub fn enter_standing(&mut self, x: f64, y: f64, cov: &Matrix2<f64>, radius: f64, hits: u32) {
        if !(x.is_finite() && y.is_finite() && radius.is_finite() && radius >= 0.0) {
            return;
        }
        let hits = hits.max(1);
        // The filter's covariance already reflects all of its detections.
        let mut info = Info::default();
        info.add(x, y, cov);
        self.counters.from_tracker += 1;
        if !self.enter(&info, radius * hits as f64, hits, &[]) {
            self.counters.map_overflow += 1;
        }
    }

    /// Enters a static obstacle observed as `info` with `hits` detections whose radii sum to
    /// `radius_sum`, at the scan times `times` (its last ones; empty when unknown): merged into
    /// a mapped obstacle it duplicates (grown to contain both), else a new entry (a new
    /// version). False when the map is full (nothing changed, nothing counted).
    fn enter(&mut self, info: &Info, radius_sum: f64, hits: u32, times: &[f64]) -> bool {
        let (x, y) = info.mean();
        let r = radius_sum / hits as f64;
        if let Some(di) = self.duplicate_of(x, y, r, times) {
            self.entries[di].merge(info, r, hits);
            self.counters.merged += 1;
            self.republish_if_moved(di);
        } else {
            let e = Entry::new(info, radius_sum, hits, times, self.next_id);
            if self.entries.push(e).is_err() {
                return false;
            }
            self.next_id += 1;
            self.bump_version();
            self.counters.entered += 1;
        }
        true
    }

    /// Associates `g` with a candidate or starts one (the velocity least squares uses `g`
    /// too).
    pub fn add_to_candidates(&mut self, g: &GlobalDetection) {
        self.add_to_candidates_with(g, g);
    }

    /// Associates `g` with a candidate or starts one; `g_track` is the same detection in the
    /// tracker's frame, which feeds the candidate's velocity least squares
    /// ([`CandidateFit::ls`]).
    pub fn add_to_candidates_with(&mut self, g: &GlobalDetection, g_track: &GlobalDetection) {
        let mut best: Option<(usize, f64)> = None;
        for (i, c) in self.candidates.iter().enumerate() {
            let (px, py) = c.predicted(g.t_s);
            let d = (g.x - px).hypot(g.y - py);
            let r = c.fit.radius;
            if d <= self.p.candidate_gate_m.max(0.5 * r.min(g.radius))
                && (r - g.radius).abs() <= self.p.radius_gate_m.max(0.25 * r)
                && best.is_none_or(|(_, b)| d < b)
                && c.last_t < g.t_s
            {
                best = Some((i, d));
            }
        }
        if let Some((i, _)) = best {
            self.candidates[i].add(g, g_track);
            return;
        }
        // The lowest free slot is also the position that keeps the list in slot order.
        let k = lowest_free_slot(&self.candidates, |c| c.slot);
        if self
            .candidates
            .insert(k, Candidate::start(k, g, g_track))
            .is_err()
        {
            self.counters.candidate_overflow += 1;
        }
    }

    /// End of a scan at `t_s`: confirms, hands over and expires candidates. Moving candidates
    /// are written to `to_tracker` (at most its length; the number written is returned).
    pub fn end_scan(&mut self, t_s: f64, to_tracker: &mut [CandidateFit]) -> usize {
        let mut handed = 0;
        let mut ci = 0;
        while ci < self.candidates.len() {
            if self.review_candidate(ci, t_s, to_tracker, &mut handed) {
                ci += 1;
            } else {
                self.candidates.remove(ci);
            }
        }
        // Mapped obstacles that walk away: out of the map, into the tracker (a new version).
        let mut i = 0;
        while i < self.entries.len() {
            let fit = self.entries[i].walked_away(ENTRY_MOTION_MIN_SPEED_MPS);
            match fit {
                Some(f) if handed < to_tracker.len() => {
                    to_tracker[handed] = f;
                    handed += 1;
                    self.entries.remove(i);
                    self.counters.to_tracker += 1;
                    self.counters.unmapped_moving += 1;
                    self.bump_version();
                }
                _ => i += 1,
            }
        }
        handed
    }

    /// [`Self::end_scan`] for candidate `ci`: expires it, hands it to the tracker (into
    /// `to_tracker[*handed]`, while there is room) or enters it into the map. False when it
    /// leaves the candidates.
    fn review_candidate(
        &mut self,
        ci: usize,
        t_s: f64,
        to_tracker: &mut [CandidateFit],
        handed: &mut usize,
    ) -> bool {
        let c = self.candidates[ci];
        if t_s - c.last_t > self.p.candidate_timeout_s {
            self.counters.candidates_expired += 1;
            return false;
        }
        let fit = c.fit;
        let ls = c.ls.at(fit.t_s);
        let (significant, speed) = motion_test(&fit, ls.as_ref());
        let rr_moving = c.moving_votes >= self.p.moving_votes;
        let fit_moving = significant && speed > self.moving_speed_min_mps;
        let within_reach = || {
            let (x, y) = c.info.mean();
            let reach = self.ego.2 * self.p.urgent_time_s;
            (x - self.ego.0).powi(2) + (y - self.ego.1).powi(2) < reach * reach
        };
        // A mover close to a driving truck goes to the tracker early (and is confirmed there
        // at once): the supervisor sees it about 0.65 s sooner.
        let urgent_move = (rr_moving || fit_moving)
            && c.hits < self.track_confirm_hits
            && c.hits >= self.p.urgent_track_hits
            && within_reach();
        if (rr_moving || fit_moving) && (c.hits >= self.track_confirm_hits || urgent_move) {
            if *handed < to_tracker.len() {
                to_tracker[*handed] = CandidateFit {
                    ls,
                    urgent: urgent_move,
                    ..fit
                };
                *handed += 1;
                self.counters.to_tracker += 1;
                return false;
            }
            return true;
        }
        let looks_moving = rr_moving || (significant && speed > self.p.static_speed_max_mps);
        let urgent = c.moving_votes == 0 && c.hits >= self.p.urgent_confirm_hits && within_reach();
        let static_ok = !looks_moving
            && (urgent
                || (c.hits >= self.p.confirm_hits
                    && c.last_t - c.first_t >= self.p.confirm_min_age_s));
        if static_ok {
            let mut times = [0.0; CANDIDATE_HISTORY];
            for (t, h) in times.iter_mut().zip(&c.hist[..c.len]) {
                *t = h[0];
            }
            if self.enter(&c.info, c.radius_sum, c.hits, &times[..c.len]) {
                return false;
            }
            if !c.overflowed {
                // Kept (so its detections do not start new candidates), counted once.
                self.candidates[ci].overflowed = true;
                self.counters.map_overflow += 1;
            }
        }
        true
    }

    /// The mapped obstacle that a confirmed candidate at `(x, y)` with mean radius `r`,
    /// detected at the scan times `times`, is the same object as (the nearest of them): their
    /// centres closer than half the sum of their radii (at least
    /// [`DUPLICATE_MIN_DISTANCE_M`]), their reported radii in the association's radius gate,
    /// and not both detected in [`CO_OBSERVED_MIN_SCANS`] of the same scans. Overlapping or
    /// nested circles the radar reports side by side are two objects and stay two entries:
    /// merging them would average their centres and radii and uncover both.
    fn duplicate_of(&self, x: f64, y: f64, r: f64, times: &[f64]) -> Option<usize> {
        let mut best: Option<(usize, f64)> = None;
        for (i, e) in self.entries.iter().enumerate() {
            let (cx, cy) = e.centre();
            let d = (x - cx).hypot(y - cy);
            let close = d < (0.5 * (r + e.r)).max(DUPLICATE_MIN_DISTANCE_M);
            let same_size = (r - e.r).abs() <= self.p.radius_gate_m.max(0.25 * r.max(e.r));
            if close
                && same_size
                && e.co_observed(times) < CO_OBSERVED_MIN_SCANS
                && best.is_none_or(|(_, b)| d < b)
            {
                best = Some((i, d));
            }
        }
        best.map(|(i, _)| i)
    }

    /// Writes the published map.
    pub fn snapshot(&self, out: &mut MapSnapshot) {
        out.version = self.version;
        out.count = self.entries.len() as u32;
        out.overflow = self.counters.map_overflow;
        for (o, e) in out.obstacles.iter_mut().zip(self.entries.iter()) {
            *o = e.published;
        }
    }
}

#[cfg(test)]
mod tests;

#[cfg(test)]
mod overlap_tests;
