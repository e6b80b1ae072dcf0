//! Warm start of the high-level planner: hybrid A* over the known map with forward and reverse
//! arc primitives, on the obstacles inflated by the footprint's covering circles and the margin,
//! with a Dubins analytic expansion ([`dubins()`], driven forward or backward) to hit the goal
//! pose exactly.
//!
//! The heuristic is the larger of the straight-line distance and a grid Dijkstra distance around
//! the obstacles grown by `margin + rear overhang` (the reference point can come no closer), so
//! it never overestimates the true cost of driving forward. The result is a collision-free,
//! kinematically feasible path (curvature within the limit) made of constant-curvature segments.
//!
//! The path starts from the truck's steering ([`StartSteer`]): it keeps the truck's curvature
//! for [`StartSteer::hold`] seconds (the optimiser's first interval, whose wheel angle is tied to
//! the truck's, see [`super::scp`]), then, until the steering could have swung across its whole
//! range ([`SearchSettings::steer_swing`]), every primitive is a *ramp* from its parent's end
//! curvature toward one of the primitive curvatures, at most as steep as the steering-rate limit
//! allows over the least time the truck can take to drive it (full acceleration from its speed,
//! from rest after a change of direction; the real speed profile is slower, so the real rate is
//! lower). So the first metres of every path are reachable from the curvature the truck has
//! (issue 15: a re-plan at +0.15 1/m used to start at −0.16 1/m, 1.7 s of steering away).

mod dubins;

pub use dubins::dubins;

use super::collision::{Bounds, Circle, Cover};
use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::f64::consts::PI;

/// Coarsening of the heuristic's grid against the search grid. 1: the heuristic's cells are the
/// search's (with 2 the 1.5-cell optimism of [`HybridAStar::h`] blurred a 0.5 m asymmetry
/// around `one_obstacle`'s obstacle, and the search took the longer side).
const HK: usize = 1;
/// The search grid reaches this far past every edge of the map [m] (rounded up to whole
/// heuristic cells), so a truck standing off the map (pushed or evaded there) still has a node
/// to start from; the map's bounds still decide which poses are free (with the start's own
/// slack, see `HighLevelPlanner`). Inside the map the cells are the same as without it.
pub const GRID_PAD_M: f64 = 20.0;

/// A constant-curvature piece of a path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// +1 forward, −1 reverse.
    pub dir: f64,
    /// Curvature [1/m] (heading change per metre of forward travel).
    pub kappa: f64,
    /// Arc length [m], ≥ 0.
    pub length: f64,
}

/// Pose after driving `s` metres (signed: negative reverses) at curvature `kappa` from `(x, y, ψ)`.
#[inline]
pub fn arc(x: f64, y: f64, psi: f64, kappa: f64, s: f64) -> (f64, f64, f64) {
    arc_sc(x, y, psi, psi.sin_cos(), kappa, s).0
}

/// [`arc`] from a pose whose `(sin ψ, cos ψ)` are known: also returns those of the end pose's
/// heading. The same values as `arc` and `ψ₂.sin_cos()`, with one sine and cosine evaluated
/// instead of three (the search checks each pose it reaches with [`Cover::pose_free_sc`]).
#[inline]
pub fn arc_sc(
    x: f64,
    y: f64,
    psi: f64,
    sc: (f64, f64),
    kappa: f64,
    s: f64,
) -> ((f64, f64, f64), (f64, f64)) {
    let (sp, cp) = sc;
    if kappa.abs() < 1e-9 {
        ((x + s * cp, y + s * sp, psi), sc)
    } else {
        let p2 = psi + kappa * s;
        let (s2, c2) = p2.sin_cos();
        ((x + (s2 - sp) / kappa, y - (c2 - cp) / kappa, p2), (s2, c2))
    }
}

/// Search settings (from `config::PlannerParams` and the vehicle).
#[derive(Debug, Clone, Copy)]
pub struct SearchSettings {
    /// Grid cell [m].
    pub resolution: f64,
    /// Heading bins.
    pub heading_bins: usize,
    /// Primitive length [m].
    pub step: f64,
    /// Curvatures per direction.
    pub n_curvatures: usize,
    /// Largest curvature used by the search [1/m].
    pub max_kappa: f64,
    /// Reversing allowed.
    pub reverse: bool,
    /// Reverse cost factor.
    pub reverse_factor: f64,
    /// Direction change cost [m].
    pub switch_cost: f64,
    /// Expansion limit.
    pub max_expansions: usize,
    /// Safety margin [m].
    pub margin: f64,
    /// Rear overhang (heuristic inflation) [m].
    pub rear_overhang: f64,
    /// Clearance kept from the map bounds [m].
    pub bound_margin: f64,
    /// Steering-rate limit as a curvature rate [1/(m s)] (the start ramps).
    pub kappa_rate: f64,
    /// Largest acceleration of the speed profile [m/s²] (least time of a start ramp).
    pub accel: f64,
    /// Forward speed limit of the speed profile [m/s].
    pub v_forward: f64,
    /// Reverse speed limit (magnitude) of the speed profile [m/s].
    pub v_reverse: f64,
}

impl SearchSettings {
    /// Time for the steering to swing across the search's whole curvature range [s]: after the
    /// start's hold and this, the start's steering no longer restricts the primitives.
    pub fn steer_swing(&self) -> f64 {
        if self.kappa_rate > 0.0 {
            2.0 * self.max_kappa / self.kappa_rate
        } else {
            0.0
        }
    }

    /// Least time to drive `s` metres starting at speed `v` (magnitude) in direction `dir`: full
    /// acceleration up to the direction's speed limit. Returns `(time, end speed)`.
    fn least_time(&self, v: f64, s: f64, dir: f64) -> (f64, f64) {
        let cap = if dir > 0.0 {
            self.v_forward
        } else {
            self.v_reverse
        }
        .max(v);
        let a = self.accel.max(1e-6);
        let v1 = (v * v + 2.0 * a * s).sqrt();
        if v1 <= cap {
            ((v1 - v) / a, v1)
        } else {
            let s_acc = (cap * cap - v * v) / (2.0 * a);
            ((cap - v) / a + (s - s_acc) / cap.max(1e-6), cap)
        }
    }
}

/// The truck's steering and speed where a search starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartSteer {
    /// Curvature the truck drives [1/m].
    pub kappa: f64,
    /// Signed speed [m/s].
    pub speed: f64,
    /// The curvature is kept for this long (least time) before it may change [s].
    pub hold: f64,
}

/// Constant-curvature pieces of one start ramp primitive.
pub const RAMP_PIECES: usize = 4;

/// A curvature-continuous start path may jump at most this much into an analytic (Dubins)
/// expansion before the steering horizon [1/m].
const RAMP_JUMP_TOLERANCE: f64 = 0.01;

/// A search result: the segments from the start, and how many of the first ones belong to the
/// start's steering ramp (they start before the hold and [`SearchSettings::steer_swing`]; the shortcut
/// pass leaves them alone).
#[derive(Debug, Clone, PartialEq)]
pub struct SearchPath {
    /// Segments from the start.
    pub segments: Vec<Segment>,
    /// Leading segments that make the start ramp.
    pub ramp_segments: usize,
}

/// Why the search gave up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SearchError {
    /// The start pose collides with the inflated map.
    StartBlocked,
    /// The goal pose collides with the inflated map.
    GoalBlocked,
    /// Open list exhausted or expansion limit reached.
    NotFound,
    /// The start pose is free but no primitive leaves it: the truck stands wedged closer to
    /// obstacles than the margin on every side it could move to.
    StartWedged,
    /// Wall-clock deadline passed.
    OutOfTime,
}

#[derive(Clone, Copy)]
struct Node {
    x: f64,
    y: f64,
    psi: f64,
    g: f64,
    parent: u32,
    dir: f64,
    /// Curvature at the node (end of its primitive).
    kappa: f64,
    /// Least time from the start to here [s].
    t: f64,
    /// Largest speed (magnitude) the truck can have here [m/s].
    v: f64,
    /// Index into the ramp pieces when the node's primitive is a start ramp, else `u32::MAX`.
    ramp: u32,
}

#[derive(PartialEq)]
struct Open(f64, u32);
impl Eq for Open {}
impl PartialOrd for Open {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Open {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}

/// Monotone priority queue of the heuristic's Dijkstra (a radix heap): every key pushed is at
/// least the last one popped, which holds there (a distance plus a positive step). Keys are the
/// bits of non-negative finite `f64` distances, which order as the distances do. An entry
/// goes to the bucket of the highest bit in which its key differs from the last popped one;
/// a pop takes bucket 0 (keys equal to the last) or, when that is empty, redistributes the
/// lowest non-empty bucket around its smallest key. Each entry moves down at most 64 times,
/// against a binary heap's sift over log n levels on every pop (6.5 % of the warm planner
/// bench on `two_obstacles` went to `BinaryHeap::pop` here). Pop order among equal distances
/// differs from the binary heap's, which leaves every final distance as it was: a cell's
/// distance is the smallest `d + w·hres` over neighbours settled with smaller distances,
/// whatever the order of equal ones. No allocation once the buckets have grown.
struct RadixHeap {
    buckets: [Vec<(u64, u32)>; 65],
    last: u64,
    len: usize,
}

impl RadixHeap {
    fn new() -> Self {
        Self {
            buckets: core::array::from_fn(|_| Vec::new()),
            last: 0,
            len: 0,
        }
    }

    fn clear(&mut self) {
        for b in &mut self.buckets {
            b.clear();
        }
        self.last = 0;
        self.len = 0;
    }

    #[inline]
    fn bucket(key: u64, last: u64) -> usize {
        (64 - (key ^ last).leading_zeros()) as usize
    }

    /// Pushes `(d, cell)`; `d` non-negative and not below the last popped distance.
    #[inline]
    fn push(&mut self, d: f64, cell: u32) {
        let key = d.to_bits();
        debug_assert!(
            d >= 0.0 && key >= self.last,
            "radix heap keys must not decrease"
        );
        self.buckets[Self::bucket(key, self.last)].push((key, cell));
        self.len += 1;
    }

    fn pop(&mut self) -> Option<(f64, u32)> {
        if self.len == 0 {
            return None;
        }
        if self.buckets[0].is_empty() {
            let i = (1..65)
                .find(|&i| !self.buckets[i].is_empty())
                .expect("len counts the entries");
            let mut moving = core::mem::take(&mut self.buckets[i]);
            self.last = moving.iter().map(|&(k, _)| k).min().expect("non-empty");
            for &(k, c) in &moving {
                self.buckets[Self::bucket(k, self.last)].push((k, c));
            }
            moving.clear();
            // Keep the emptied bucket's capacity for the next time it fills.
            self.buckets[i] = moving;
        }
        let (k, c) = self.buckets[0].pop().expect("bucket 0 holds the minimum");
        self.len -= 1;
        Some((f64::from_bits(k), c))
    }
}

/// Reusable hybrid A* workspace over one map.
pub struct HybridAStar {
    b: Bounds,
    /// Cells of the grid before the map's lower x and y edges ([`GRID_PAD_M`]; a multiple of
    /// `HK`).
    pad: usize,
    /// Heuristic cells of the map itself (without the pad): the Dijkstra stays on them.
    hnx0: usize,
    hny0: usize,
    nx: usize,
    ny: usize,
    stamp: Vec<u32>,
    /// Node holding each (cell, heading bin) in the current search (valid where `stamp` is
    /// current): its cost is the node's own exact `g` (an f32 copy of `g` rounded by more than
    /// the staleness tolerance and dropped live nodes).
    best: Vec<u32>,
    gen: u32,
    hgrid: Vec<f64>,
    hnx: usize,
    hny: usize,
    /// Clearance of each cell centre to the nearest obstacle boundary [m], capped at the
    /// largest value any test compares it with (see [`Self::build_field`]).
    dfield: Vec<f32>,
    nodes: Vec<Node>,
    /// Piece curvatures of the start-ramp primitives.
    ramps: Vec<[f64; RAMP_PIECES]>,
    open: BinaryHeap<Open>,
    dij: RadixHeap,
}

impl HybridAStar {
    /// Allocates the grids for `b` at `s.resolution` and `s.heading_bins`.
    pub fn new(b: Bounds, s: &SearchSettings) -> Self {
        let nx0 = (((b.x_max - b.x_min) / s.resolution).ceil() as usize).max(1);
        let ny0 = (((b.y_max - b.y_min) / s.resolution).ceil() as usize).max(1);
        let pad = (GRID_PAD_M / (s.resolution * HK as f64)).ceil() as usize * HK;
        let (hnx0, hny0) = (nx0.div_ceil(HK), ny0.div_ceil(HK));
        let nx = hnx0 * HK + 2 * pad;
        let ny = hny0 * HK + 2 * pad;
        let n3 = nx * ny * s.heading_bins;
        Self {
            b,
            pad,
            hnx0,
            hny0,
            nx,
            ny,
            stamp: vec![0; n3],
            best: vec![0; n3],
            gen: 0,
            hgrid: vec![0.0; nx.div_ceil(HK) * ny.div_ceil(HK)],
            hnx: nx.div_ceil(HK),
            hny: ny.div_ceil(HK),
            dfield: vec![0.0; nx * ny],
            nodes: Vec::with_capacity(1 << 14),
            ramps: Vec::with_capacity(256),
            open: BinaryHeap::with_capacity(1 << 14),
            dij: RadixHeap::new(),
        }
    }

    fn cell(&self, x: f64, y: f64, res: f64) -> Option<usize> {
        // The map's own cell index (as without the pad), then shifted by the pad.
        let ix = ((x - self.b.x_min) / res).floor() + self.pad as f64;
        let iy = ((y - self.b.y_min) / res).floor() + self.pad as f64;
        if ix < 0.0 || iy < 0.0 || ix as usize >= self.nx || iy as usize >= self.ny {
            return None;
        }
        Some(ix as usize * self.ny + iy as usize)
    }

    /// Fills the clearance field. Only whether a cell's clearance reaches a threshold below
    /// `cap` is ever asked, so each obstacle updates only the cells within `r + cap` of its
    /// centre and every other cell keeps `cap` (the whole-grid loop over every obstacle took
    /// milliseconds on the larger maps).
    fn build_field(&mut self, obstacles: &[Circle], res: f64, cap: f64) {
        self.dfield.fill(cap as f32);
        let (nx, ny) = (self.nx as isize, self.ny as isize);
        let pad = self.pad as isize;
        for o in obstacles {
            let reach = o.r + cap;
            // Padded indices; centres from the map's own index (ix - pad), as without the pad.
            let lo =
                |c: f64, m: f64| ((((c - reach - m) / res - 0.5).floor() as isize) + pad).max(0);
            let hi = |c: f64, m: f64, n: isize| {
                ((((c + reach - m) / res - 0.5).ceil() as isize) + pad).min(n - 1)
            };
            for ix in lo(o.x, self.b.x_min)..=hi(o.x, self.b.x_min, nx) {
                let dx = self.b.x_min + ((ix - pad) as f64 + 0.5) * res - o.x;
                for iy in lo(o.y, self.b.y_min)..=hi(o.y, self.b.y_min, ny) {
                    let dy = self.b.y_min + ((iy - pad) as f64 + 0.5) * res - o.y;
                    let d = ((dx * dx + dy * dy).sqrt() - o.r) as f32;
                    let f = &mut self.dfield[ix as usize * self.ny + iy as usize];
                    if d < *f {
                        *f = d;
                    }
                }
            }
        }
    }

    /// [`Cover::pose_free`] with a fast path: a covering circle whose cell is farther from every
    /// obstacle than its inflated radius plus half a cell diagonal needs no exact test.
    #[allow(clippy::too_many_arguments)]
    fn free(
        &self,
        x: f64,
        y: f64,
        sc: (f64, f64),
        obstacles: &[Circle],
        cover: &Cover,
        s: &SearchSettings,
    ) -> bool {
        let b = &self.b;
        let res = s.resolution;
        let (sn, cs) = sc;
        let need = (cover.radius + s.margin + 0.71 * res) as f32;
        let mut all_far = true;
        for j in 0..cover.n {
            let d = cover.offsets[j];
            let cx = x + d * cs;
            let cy = y + d * sn;
            let rb = cover.radius + s.bound_margin;
            if cx - rb < b.x_min || cx + rb > b.x_max || cy - rb < b.y_min || cy + rb > b.y_max {
                return false;
            }
            match self.cell(cx, cy, res) {
                Some(c) if self.dfield[c] >= need => {}
                _ => all_far = false,
            }
        }
        all_far || cover.pose_free_sc(x, y, sc, obstacles, b, s.margin, s.bound_margin)
    }

    fn segments_free(
        &self,
        start: (f64, f64, f64),
        segs: &[Segment],
        obstacles: &[Circle],
        cover: &Cover,
        s: &SearchSettings,
    ) -> bool {
        let mut p = start;
        let mut sc = p.2.sin_cos();
        for q in segs {
            let n = ((q.length / 0.5).ceil() as usize).max(1);
            for i in 1..=n {
                let (r, rsc) = arc_sc(
                    p.0,
                    p.1,
                    p.2,
                    sc,
                    q.kappa,
                    q.dir * q.length * i as f64 / n as f64,
                );
                if !self.free(r.0, r.1, rsc, obstacles, cover, s) {
                    return false;
                }
            }
            (p, sc) = arc_sc(p.0, p.1, p.2, sc, q.kappa, q.dir * q.length);
        }
        true
    }

    /// Grid Dijkstra from the goal around obstacles grown by `margin + rear_overhang`.
    fn hcell(&self, x: f64, y: f64, res: f64) -> Option<usize> {
        let hres = res * HK as f64;
        let hpad = (self.pad / HK) as f64;
        let ix = ((x - self.b.x_min) / hres).floor() + hpad;
        let iy = ((y - self.b.y_min) / hres).floor() + hpad;
        if ix < 0.0 || iy < 0.0 || ix as usize >= self.hnx || iy as usize >= self.hny {
            return None;
        }
        Some(ix as usize * self.hny + iy as usize)
    }

    /// Grid Dijkstra from the goal, on cells `HK` times coarser than the search grid, around
    /// the obstacles grown by `margin + rear_overhang`.
    fn heuristic_grid(&mut self, gx: f64, gy: f64, s: &SearchSettings) {
        let res = s.resolution;
        let hres = res * HK as f64;
        self.hgrid.fill(f64::INFINITY);
        let grow = s.margin + s.rear_overhang;
        // Cell-centre test, kept optimistic by three quarters of a cell.
        let limit = (grow - 0.75 * hres) as f32;
        let Some(g) = self.hcell(gx, gy, res) else {
            return;
        };
        self.hgrid[g] = 0.0;
        self.dij.clear();
        self.dij.push(0.0, g as u32);
        // The Dijkstra runs on the map's own cells only (padded indices `hpad..hpad + hnx0`): off
        // the map it would find ways round obstacles that no free pose can take.
        let hpad = (self.pad / HK) as isize;
        let (x_lo, x_hi) = (hpad, hpad + self.hnx0 as isize);
        let (y_lo, y_hi) = (hpad, hpad + self.hny0 as isize);
        while let Some((d, c)) = self.dij.pop() {
            let c = c as usize;
            // Stale entry (the cell was reached more cheaply since). The distances are kept in
            // f64: with f32 storage a rounded-up distance let every duplicate entry through
            // again, 10–18 pops per cell.
            if d > self.hgrid[c] {
                continue;
            }
            let ix = (c / self.hny) as isize;
            let iy = (c % self.hny) as isize;
            for (dx, dy, w) in [
                (1, 0, 1.0),
                (-1, 0, 1.0),
                (0, 1, 1.0),
                (0, -1, 1.0),
                (1, 1, std::f64::consts::SQRT_2),
                (1, -1, std::f64::consts::SQRT_2),
                (-1, 1, std::f64::consts::SQRT_2),
                (-1, -1, std::f64::consts::SQRT_2),
            ] {
                let jx = ix + dx;
                let jy = iy + dy;
                if jx < x_lo || jy < y_lo || jx >= x_hi || jy >= y_hi {
                    continue;
                }
                let n = jx as usize * self.hny + jy as usize;
                let nd = d + w * hres;
                if nd < self.hgrid[n] {
                    // With HK = 1 the heuristic cell is the search cell of the same index (its
                    // centre's cell); else the search cell holding the heuristic cell's centre.
                    let blocked = if HK == 1 {
                        self.dfield[n] < limit
                    } else {
                        let cx = self.b.x_min + ((jx - hpad) as f64 + 0.5) * hres;
                        let cy = self.b.y_min + ((jy - hpad) as f64 + 0.5) * hres;
                        !matches!(self.cell(cx, cy, res), Some(f) if self.dfield[f] >= limit)
                    };
                    if blocked {
                        continue;
                    }
                    self.hgrid[n] = nd;
                    self.dij.push(nd, n as u32);
                }
            }
        }
    }

    fn h(&self, x: f64, y: f64, gx: f64, gy: f64, res: f64) -> f64 {
        let e = (x - gx).hypot(y - gy);
        match self.hcell(x, y, res) {
            Some(c) if self.hgrid[c].is_finite() => e.max(self.hgrid[c] - 1.5 * res * HK as f64),
            _ => e,
        }
    }

    /// Searches a path from `start` to `goal` (poses `(x, y, ψ)`); `start_dir` restricts the
    /// first primitive's direction (0: either). With `steer` the first primitives ramp from the
    /// truck's curvature at the steering-rate limit (module documentation); without it the
    /// first primitive may take any curvature.
    #[allow(clippy::too_many_arguments)]
    pub fn search(
        &mut self,
        start: (f64, f64, f64),
        start_dir: f64,
        steer: Option<StartSteer>,
        goal: (f64, f64, f64),
        obstacles: &[Circle],
        cover: &Cover,
        s: &SearchSettings,
        deadline: std::time::Instant,
    ) -> Result<SearchPath, SearchError> {
        let b = self.b;
        if !cover.pose_free(
            start.0,
            start.1,
            start.2,
            obstacles,
            &b,
            s.margin,
            s.bound_margin,
        ) {
            return Err(SearchError::StartBlocked);
        }
        if !cover.pose_free(
            goal.0,
            goal.1,
            goal.2,
            obstacles,
            &b,
            s.margin,
            s.bound_margin,
        ) {
            return Err(SearchError::GoalBlocked);
        }
        // Largest threshold compared with the field: `free`'s and the heuristic's, plus a metre.
        let cap =
            (cover.radius + s.margin + 0.71 * s.resolution).max(s.margin + s.rear_overhang) + 1.0;
        self.build_field(obstacles, s.resolution, cap);
        self.heuristic_grid(goal.0, goal.1, s);
        self.gen = self.gen.wrapping_add(1);
        if self.gen == 0 {
            self.stamp.fill(0);
            self.gen = 1;
        }
        self.nodes.clear();
        self.ramps.clear();
        self.open.clear();
        let res = s.resolution;
        let nb = s.heading_bins;
        let key = |this: &Self, x: f64, y: f64, psi: f64| -> Option<usize> {
            let c = this.cell(x, y, res)?;
            let t = psi.rem_euclid(2.0 * PI) / (2.0 * PI) * nb as f64;
            Some(c * nb + (t as usize).min(nb - 1))
        };
        let horizon = steer.map_or(0.0, |st| st.hold.max(0.0) + s.steer_swing());
        let hold = steer.map_or(0.0, |st| st.hold.max(0.0));
        let start_speed = steer.map_or(0.0, |st| st.speed);
        self.nodes.push(Node {
            x: start.0,
            y: start.1,
            psi: start.2,
            g: 0.0,
            parent: u32::MAX,
            dir: if start_dir == 0.0 { 0.0 } else { start_dir },
            kappa: steer.map_or(0.0, |st| st.kappa),
            t: 0.0,
            v: start_speed.abs(),
            ramp: u32::MAX,
        });
        // Speed (magnitude) at which a primitive in direction `dir` leaves node `n`: from rest
        // after a change of direction (or leaving a standstill the other way).
        let v_in = |n: &Node, dir: f64| -> f64 {
            if n.parent == u32::MAX {
                if start_speed * dir > 0.0 {
                    start_speed.abs()
                } else {
                    0.0
                }
            } else if n.dir == dir {
                n.v
            } else {
                0.0
            }
        };
        self.open
            .push(Open(self.h(start.0, start.1, goal.0, goal.1, res), 0));
        let r_min = 1.0 / s.max_kappa;
        let mut expansions = 0usize;
        let sub = ((s.step / 0.5).ceil() as usize).max(1);
        let piece = s.step / RAMP_PIECES as f64;
        let piece_sub = ((piece / 0.5).ceil() as usize).max(1);
        let mut solution: Option<(f64, u32, [Segment; 3])> = None;
        let mut first_found = 0usize;
        while let Some(Open(f_pop, idx)) = self.open.pop() {
            let n = self.nodes[idx as usize];
            let Some(k) = key(self, n.x, n.y, n.psi) else {
                continue;
            };
            if self.stamp[k] == self.gen && self.best[k] != idx {
                continue;
            }
            expansions += 1;
            if expansions > s.max_expansions {
                break;
            }
            if expansions.is_multiple_of(128) && std::time::Instant::now() > deadline {
                if solution.is_some() {
                    break;
                }
                return Err(SearchError::OutOfTime);
            }
            if let Some((cost, _, _)) = &solution {
                if f_pop >= *cost || expansions > first_found + 400 {
                    break;
                }
            }
            let ramping = n.t < horizon;
            // Analytic expansion: every node near the goal, every 8th further away.
            let dgoal = (n.x - goal.0).hypot(n.y - goal.1);
            if dgoal < 4.0 * r_min + 10.0 || expansions.is_multiple_of(8) {
                for dir in [1.0, -1.0] {
                    if dir < 0.0 && !s.reverse {
                        continue;
                    }
                    if n.parent == u32::MAX && start_dir != 0.0 && dir != start_dir {
                        continue;
                    }
                    let factor = if dir < 0.0 { s.reverse_factor } else { 1.0 };
                    let switch = if n.dir != 0.0 && n.dir != dir {
                        s.switch_cost
                    } else {
                        0.0
                    };
                    // A Dubins path is no shorter than the straight line: an expansion that
                    // could not beat the solution so far even along it needs no Dubins path
                    // (about a third of the search's time went into them on u_turn).
                    if solution
                        .as_ref()
                        .is_some_and(|b| n.g + dgoal * factor + switch >= b.0 + 1e-9)
                    {
                        continue;
                    }
                    if let Some(segs) = dubins((n.x, n.y, n.psi), goal, r_min, dir) {
                        // Before the steering horizon the Dubins path must continue the
                        // node's curvature until the horizon.
                        if ramping
                            && !continues_curvature(&segs, n.kappa, n.t, v_in(&n, dir), horizon, s)
                        {
                            continue;
                        }
                        let len: f64 = segs.iter().map(|q| q.length).sum();
                        let cost = n.g + len * factor + switch;
                        if solution.as_ref().is_none_or(|b| cost < b.0)
                            && self.segments_free((n.x, n.y, n.psi), &segs, obstacles, cover, s)
                        {
                            if solution.is_none() {
                                first_found = expansions;
                            }
                            solution = Some((cost, idx, segs));
                        }
                    }
                }
            }
            // Every primitive starts from the node's heading.
            let node_sc = n.psi.sin_cos();
            for di in 0..2 {
                let dir = if di == 0 { 1.0 } else { -1.0 };
                if dir < 0.0 && !s.reverse {
                    continue;
                }
                if n.parent == u32::MAX && start_dir != 0.0 && dir != start_dir {
                    continue;
                }
                let v0 = v_in(&n, dir);
                // Ramp targets: the primitive curvatures, and (while ramping) holding the
                // node's own curvature.
                let n_targets = s.n_curvatures + usize::from(ramping);
                let mut ramp_ends: Vec<(f64, f64)> = Vec::new();
                for ci in 0..n_targets {
                    let kappa = if ci == s.n_curvatures {
                        n.kappa.clamp(-s.max_kappa, s.max_kappa)
                    } else if s.n_curvatures == 1 {
                        0.0
                    } else {
                        -s.max_kappa + 2.0 * s.max_kappa * ci as f64 / (s.n_curvatures - 1) as f64
                    };
                    let mut ok = true;
                    let mut p = (n.x, n.y, n.psi);
                    let mut psc = node_sc;
                    let (kappa_end, t_end, v_end, pieces) = if ramping {
                        let mut pieces = [0.0; RAMP_PIECES];
                        let (mut kc, mut t, mut v) = (n.kappa, n.t, v0);
                        'ramp: for pc in pieces.iter_mut() {
                            let (dt, v1) = s.least_time(v, piece, dir);
                            // The part of the piece after the hold may ramp.
                            let ramp_t = (t + dt - t.max(hold)).clamp(0.0, dt);
                            let dk =
                                (kappa - kc).clamp(-s.kappa_rate * ramp_t, s.kappa_rate * ramp_t);
                            // The curvature's mean over the piece.
                            *pc = if dt > 1e-12 {
                                kc + 0.5 * dk * ramp_t / dt
                            } else {
                                kc
                            };
                            for i in 1..=piece_sub {
                                let (r, rsc) = arc_sc(
                                    p.0,
                                    p.1,
                                    p.2,
                                    psc,
                                    *pc,
                                    dir * piece * i as f64 / piece_sub as f64,
                                );
                                if !cover.pose_free_sc(
                                    r.0,
                                    r.1,
                                    rsc,
                                    obstacles,
                                    &b,
                                    s.margin,
                                    s.bound_margin,
                                ) {
                                    ok = false;
                                    break 'ramp;
                                }
                            }
                            (p, psc) = arc_sc(p.0, p.1, p.2, psc, *pc, dir * piece);
                            kc += dk;
                            t += dt;
                            v = v1;
                        }
                        // Targets that the steering cannot tell apart give the same ramp.
                        let e = (kc, pieces[RAMP_PIECES - 1]);
                        if ok
                            && ramp_ends
                                .iter()
                                .any(|q| (q.0 - e.0).abs() < 1e-9 && (q.1 - e.1).abs() < 1e-9)
                        {
                            continue;
                        }
                        ramp_ends.push(e);
                        (kc, t, v, Some(pieces))
                    } else {
                        for i in 1..=sub {
                            let step = dir * s.step * i as f64 / sub as f64;
                            (p, psc) = arc_sc(n.x, n.y, n.psi, node_sc, kappa, step);
                            if !cover.pose_free_sc(
                                p.0,
                                p.1,
                                psc,
                                obstacles,
                                &b,
                                s.margin,
                                s.bound_margin,
                            ) {
                                ok = false;
                                break;
                            }
                        }
                        let (dt, v1) = s.least_time(v0, s.step, dir);
                        (kappa, n.t + dt, v1, None)
                    };
                    if !ok {
                        continue;
                    }
                    let Some(k2) = key(self, p.0, p.1, p.2) else {
                        continue;
                    };
                    let mut g = n.g + s.step * if dir < 0.0 { s.reverse_factor } else { 1.0 };
                    if n.dir != 0.0 && n.dir != dir {
                        g += s.switch_cost;
                    }
                    // Mild preference for straight and steady steering.
                    g += s.step * (0.05 * kappa_end.abs() + 0.3 * (kappa_end - n.kappa).abs())
                        / s.max_kappa;
                    if self.stamp[k2] == self.gen && self.nodes[self.best[k2] as usize].g <= g {
                        continue;
                    }
                    self.stamp[k2] = self.gen;
                    let id = self.nodes.len() as u32;
                    self.best[k2] = id;
                    let ramp = match pieces {
                        Some(pc) => {
                            self.ramps.push(pc);
                            (self.ramps.len() - 1) as u32
                        }
                        None => u32::MAX,
                    };
                    self.nodes.push(Node {
                        x: p.0,
                        y: p.1,
                        psi: p.2,
                        g,
                        parent: idx,
                        dir,
                        kappa: kappa_end,
                        t: t_end,
                        v: v_end,
                        ramp,
                    });
                    // Weighted A* (ε = 1.5): a good, fast warm start is what is needed here.
                    let f = g + 1.5 * self.h(p.0, p.1, goal.0, goal.1, res);
                    self.open.push(Open(f, id));
                }
            }
        }
        match solution {
            Some((_, idx, segs)) => {
                let mut out = self.reconstruct(idx, s.step);
                out.extend(segs.iter().filter(|q| q.length > 1e-9));
                let ramp_segments = match steer {
                    Some(st) => ramp_prefix(&out, st.speed, horizon, s),
                    None => 0,
                };
                Ok(SearchPath {
                    segments: out,
                    ramp_segments,
                })
            }
            None if self.nodes.len() == 1 => Err(SearchError::StartWedged),
            None => Err(SearchError::NotFound),
        }
    }

    /// Shortens a path found by [`Self::search`] (same obstacles and settings, right after it):
    /// within each run of one driving direction, the longest stretch between two of its poses
    /// that a collision-free Dubins path of turning radius `radius` drives in less distance is
    /// replaced by that Dubins path. The weighted search's detours and grid-snapped wiggles
    /// would otherwise cost the optimiser many trust-region steps to pull straight. At most
    /// `tries` candidate stretches are checked per pose. The first `keep` segments (the start's
    /// steering ramp, [`SearchPath::ramp_segments`]) are kept as they are.
    #[allow(clippy::too_many_arguments)]
    pub fn shortcut(
        &self,
        start: (f64, f64, f64),
        segs: &[Segment],
        keep: usize,
        obstacles: &[Circle],
        cover: &Cover,
        s: &SearchSettings,
        radius: f64,
        tries: usize,
    ) -> Vec<Segment> {
        let m = segs.len();
        let mut poses = Vec::with_capacity(m + 1);
        let mut p = start;
        poses.push(p);
        for q in segs {
            p = arc(p.0, p.1, p.2, q.kappa, q.dir * q.length);
            poses.push(p);
        }
        let mut out = Vec::with_capacity(m);
        let keep = keep.min(m);
        out.extend_from_slice(&segs[..keep]);
        let mut i = keep;
        while i < m {
            let dir = segs[i].dir;
            let mut e = i;
            while e < m && segs[e].dir == dir {
                e += 1;
            }
            // Candidate ends e, e − stride, … down to i + 2.
            let stride = ((e - i) / tries.max(1)).max(1);
            let mut found = None;
            let mut j = e;
            while j >= i + 2 {
                let old: f64 = segs[i..j].iter().map(|q| q.length).sum();
                if let Some(d) = dubins(poses[i], poses[j], radius, dir) {
                    let len: f64 = d.iter().map(|q| q.length).sum();
                    if len < old - 1e-3 && self.segments_free(poses[i], &d, obstacles, cover, s) {
                        found = Some((j, d));
                        break;
                    }
                }
                if j < i + 2 + stride {
                    break;
                }
                j -= stride;
            }
            match found {
                Some((j, d)) => {
                    out.extend(d.iter().filter(|q| q.length > 1e-9));
                    i = j;
                }
                None => {
                    out.push(segs[i]);
                    i += 1;
                }
            }
        }
        out
    }

    fn reconstruct(&self, mut idx: u32, step: f64) -> Vec<Segment> {
        let mut segs = Vec::new();
        while self.nodes[idx as usize].parent != u32::MAX {
            let n = self.nodes[idx as usize];
            if n.ramp == u32::MAX {
                segs.push(Segment {
                    dir: n.dir,
                    kappa: n.kappa,
                    length: step,
                });
            } else {
                for &kappa in self.ramps[n.ramp as usize].iter().rev() {
                    segs.push(Segment {
                        dir: n.dir,
                        kappa,
                        length: step / RAMP_PIECES as f64,
                    });
                }
            }
            idx = n.parent;
        }
        segs.reverse();
        segs
    }
}

/// Segments at the start of `segs` that begin before `horizon` seconds (least time, from the
/// start speed `speed`; from rest after a change of direction).
pub fn ramp_prefix(segs: &[Segment], speed: f64, horizon: f64, s: &SearchSettings) -> usize {
    let mut t = 0.0;
    let mut v = speed.abs();
    let mut prev_dir = if speed.abs() > 0.0 {
        speed.signum()
    } else {
        0.0
    };
    for (i, q) in segs.iter().enumerate() {
        if t >= horizon {
            return i;
        }
        if q.dir != prev_dir {
            v = 0.0;
        }
        let (dt, v1) = s.least_time(v, q.length, q.dir);
        t += dt;
        v = v1;
        prev_dir = q.dir;
    }
    segs.len()
}

/// `true` when every segment of `segs` that starts before `horizon` keeps the curvature `kappa`
/// (within [`RAMP_JUMP_TOLERANCE`]), driving from a node reached at least `t` seconds after the
/// start at speed `v`.
fn continues_curvature(
    segs: &[Segment],
    kappa: f64,
    t: f64,
    v: f64,
    horizon: f64,
    s: &SearchSettings,
) -> bool {
    let (mut t, mut v) = (t, v);
    for q in segs.iter().filter(|q| q.length > 1e-9) {
        if t >= horizon {
            return true;
        }
        if (q.kappa - kappa).abs() > RAMP_JUMP_TOLERANCE {
            return false;
        }
        let (dt, v1) = s.least_time(v, q.length, q.dir);
        t += dt;
        v = v1;
    }
    true
}

/// Distance [m] the truck covers in `t` seconds at least (full acceleration from speed `v`
/// (magnitude) up to the direction's limit): the inverse of [`SearchSettings::least_time`].
fn least_distance(s: &SearchSettings, v: f64, t: f64, dir: f64) -> f64 {
    let cap = if dir > 0.0 { s.v_forward } else { s.v_reverse }.max(v);
    let a = s.accel.max(1e-6);
    let t_acc = ((cap - v) / a).max(0.0);
    if t <= t_acc {
        v * t + 0.5 * a * t * t
    } else {
        v * t_acc + 0.5 * a * t_acc * t_acc + cap * (t - t_acc)
    }
}

/// The direct connection from `start` to `goal` that lets a plan skip the search (issue 21):
/// the start's curvature held for `reach_t` seconds (least time, as the shortcut pass keeps
/// the start's steering ramp: after `reach_t` the steering can reach any curvature of the
/// Dubins arcs from the truck's), then the shortest forward Dubins path of turning radius
/// `radius` to the goal. `Some` only when every pose along it is free under exactly the test of
/// the search's expansions ([`Cover::pose_free`] every 0.5 m at the search's margins, the start
/// and goal poses included), so the path is one the search could have returned. Forward only
/// (a Reeds–Shepp connection with cusps would need the search's direction costs to compare):
/// `None` when the first motion must be reverse (`start_dir < 0`) or the truck's curvature lies
/// beyond the search's.
#[allow(clippy::too_many_arguments)]
pub fn direct_connection(
    start: (f64, f64, f64),
    start_dir: f64,
    steer: StartSteer,
    reach_t: f64,
    goal: (f64, f64, f64),
    obstacles: &[Circle],
    cover: &Cover,
    b: &Bounds,
    s: &SearchSettings,
    radius: f64,
) -> Option<SearchPath> {
    if start_dir < 0.0 || steer.speed < 0.0 || steer.kappa.abs() > s.max_kappa {
        return None;
    }
    let free =
        |p: (f64, f64, f64)| cover.pose_free(p.0, p.1, p.2, obstacles, b, s.margin, s.bound_margin);
    if !free(start) || !free(goal) {
        return None;
    }
    let lead = Segment {
        dir: 1.0,
        kappa: steer.kappa,
        length: least_distance(s, steer.speed.abs(), reach_t.max(0.0), 1.0),
    };
    let p1 = arc(start.0, start.1, start.2, lead.kappa, lead.length);
    let d = dubins(p1, goal, radius, 1.0)?;
    let mut segments = Vec::with_capacity(4);
    segments.push(lead);
    segments.extend(d.iter().filter(|q| q.length > 1e-9));
    segments_free(
        start,
        &segments,
        obstacles,
        cover,
        b,
        s.margin,
        s.bound_margin,
    )
    .then_some(SearchPath {
        segments,
        ramp_segments: 1,
    })
}

/// True when every pose along `segs` (sampled every 0.5 m) is free.
#[allow(clippy::too_many_arguments)]
pub fn segments_free(
    start: (f64, f64, f64),
    segs: &[Segment],
    obstacles: &[Circle],
    cover: &Cover,
    b: &Bounds,
    margin: f64,
    bound_margin: f64,
) -> bool {
    let mut p = start;
    let mut sc = p.2.sin_cos();
    for q in segs {
        let n = ((q.length / 0.5).ceil() as usize).max(1);
        for i in 1..=n {
            let (r, rsc) = arc_sc(
                p.0,
                p.1,
                p.2,
                sc,
                q.kappa,
                q.dir * q.length * i as f64 / n as f64,
            );
            if !cover.pose_free_sc(r.0, r.1, rsc, obstacles, b, margin, bound_margin) {
                return false;
            }
        }
        (p, sc) = arc_sc(p.0, p.1, p.2, sc, q.kappa, q.dir * q.length);
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arc_from_known_sines_is_arc_and_its_end_heading_sines_to_the_bit() {
        // The search chains arc_sc from each pose's carried (sin ψ, cos ψ); its poses and the
        // sines handed to the collision check must be those of arc and ψ.sin_cos() exactly.
        let mut seed = 987654321u64;
        let mut u = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for i in 0..20_000 {
            let (x, y) = (200.0 * u() - 100.0, 200.0 * u() - 100.0);
            let psi = 40.0 * u() - 20.0;
            // Straight (|κ| < 1e-9) now and then, else up to the search's curvatures.
            let kappa = if i % 7 == 0 { 1e-10 } else { 0.4 * u() - 0.2 };
            let len = 12.0 * u() - 6.0;
            let (p, sc) = arc_sc(x, y, psi, psi.sin_cos(), kappa, len);
            let q = arc(x, y, psi, kappa, len);
            assert_eq!(
                (p.0.to_bits(), p.1.to_bits(), p.2.to_bits()),
                (q.0.to_bits(), q.1.to_bits(), q.2.to_bits())
            );
            let want = q.2.sin_cos();
            assert_eq!(
                (sc.0.to_bits(), sc.1.to_bits()),
                (want.0.to_bits(), want.1.to_bits())
            );
        }
    }

    #[test]
    fn radix_heap_pops_the_keys_of_a_binary_heap_in_the_same_order() {
        // A Dijkstra-like load: every push is a popped key plus a positive step (1 or √2 cells,
        // as the heuristic's grid), with many equal keys. The sequence of popped keys must be
        // the binary heap's to the bit (among equal keys the cells may come in another order).
        let mut r = RadixHeap::new();
        let mut b = BinaryHeap::new();
        let mut seed = 12345u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as u32
        };
        for round in 0..3 {
            r.clear();
            b.clear();
            r.push(0.0, 0);
            b.push(Open(0.0, 0));
            let (mut popped, mut cells) = (0usize, 1u32);
            while let Some((d, _)) = r.pop() {
                let Open(e, _) = b.pop().expect("the same number of entries");
                assert_eq!(d.to_bits(), e.to_bits(), "round {round}, pop {popped}");
                popped += 1;
                if cells < 20_000 {
                    for _ in 0..(next() % 4) {
                        let w = if next() % 2 == 0 {
                            1.0
                        } else {
                            std::f64::consts::SQRT_2
                        };
                        let nd = d + w * 0.5;
                        r.push(nd, cells);
                        b.push(Open(nd, cells));
                        cells += 1;
                    }
                }
            }
            assert!(
                b.pop().is_none(),
                "round {round}: the binary heap has entries left"
            );
            assert_eq!(popped, cells as usize, "round {round}");
        }
    }
}
