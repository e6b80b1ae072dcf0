//! `truck-sim generate`: random obstacle fields from the distributions documented in the
//! README ("Generated fields"), each labelled feasible or infeasible by the planner's own
//! hybrid A* search (the label: `generate/feasibility.rs`).
//!
//! Field `i` of seed `S` is drawn from its own stream (`plant_sim::rng::Rng::stream(S, i)`, the
//! plant's xoshiro256\*\*, so a dependency update cannot change a field), and every number is
//! rounded to the precision it is written with before it is checked, so the same `S` always
//! gives the same files, whatever the count, and the checks see exactly what the file says.

use ipc_types::geometry::{wrap_angle, Footprint};
use planner::collision::{Bounds, Circle, Cover};
use plant_sim::rng::Rng;
use serde::Serialize;
use std::f64::consts::{FRAC_PI_2, PI};
use std::fmt::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

mod feasibility;
use feasibility::{mover_reaches_the_start, Feasibility};

/// Map of every generated field [m]: 160 m × 100 m.
pub const MAP: Bounds = Bounds {
    x_min: 0.0,
    x_max: 160.0,
    y_min: -50.0,
    y_max: 50.0,
};
/// `duration_s` of every generated field [s].
pub const DURATION_S: f64 = 240.0;
/// Smallest footprint clearance of the start and goal poses to a static obstacle and to the map
/// edge [m].
pub const POSE_CLEARANCE_M: f64 = 1.5;
/// Smallest footprint clearance of a moving obstacle's start position to the truck's start
/// footprint [m] (and, for a standing one, to the goal footprint: twice this).
pub const MOVER_CLEARANCE_M: f64 = 1.5;
/// Expansion limit of the feasibility search (10× the planner's default of 60 000).
pub const FEASIBILITY_EXPANSIONS: u32 = 600_000;
/// Wall-clock limit of one feasibility search [s] (a search that hits it is "undecided", and
/// labelled infeasible with that reason).
pub const FEASIBILITY_DEADLINE_S: f64 = 60.0;
/// Nominal arrival time model of the truck at a point of its route, for timing the crossers:
/// `FIRST_MOVE_S + distance / NOMINAL_SPEED_MPS` [s].
pub const FIRST_MOVE_S: f64 = 2.0;
/// See [`FIRST_MOVE_S`] [m/s].
pub const NOMINAL_SPEED_MPS: f64 = 5.0;

fn r3(x: f64) -> f64 {
    (x * 1e3).round() / 1e3
}
fn r6(x: f64) -> f64 {
    (x * 1e6).round() / 1e6
}

/// One moving obstacle of a field.
#[derive(Debug, Clone)]
struct Mover {
    x: f64,
    y: f64,
    heading: f64,
    speed: f64,
    radius: f64,
    model: &'static str,
    turn_rate: f64,
    start_time_s: f64,
    /// "edge", "hidden" or "standing".
    placement: &'static str,
}

/// Labels of how a field was drawn (written to fields.json for sorting failures by class).
#[derive(Debug, Clone, Serialize)]
struct Tags {
    placement: &'static str,
    start_heading: &'static str,
    goal_heading: &'static str,
    start_goal_distance_m: f64,
    static_obstacles: usize,
    nested_pairs: usize,
    overlapping_pairs: usize,
    largest_cluster: usize,
    static_resampled: u32,
    static_dropped: u32,
    moving: Vec<String>,
    moving_dropped: u32,
}

/// A drawn field.
struct Field {
    name: String,
    seed: u64,
    start: (f64, f64, f64),
    goal: (f64, f64, f64),
    statics: Vec<Circle>,
    movers: Vec<Mover>,
    tags: Tags,
}

/// The geometry every check of a drawn field uses.
struct Checker {
    fp: Footprint,
    cover: Cover,
    margin: f64,
    bound_margin: f64,
}

impl Checker {
    fn new(params: &config::Params) -> Self {
        let fp = params.vehicle.footprint();
        Self {
            fp,
            cover: Cover::new(&fp, params.planner.covering_circles as usize),
            margin: params.planner.margin_m,
            bound_margin: params.planner.accept_clearance_m,
        }
    }

    /// Footprint clearance of pose `p` to the map edge [m].
    fn edge_clearance(&self, p: (f64, f64, f64)) -> f64 {
        let (s, c) = p.2.sin_cos();
        let mut d = f64::INFINITY;
        for (a, b) in [
            (self.fp.front_m, self.fp.half_width_m),
            (self.fp.front_m, -self.fp.half_width_m),
            (-self.fp.rear_m, self.fp.half_width_m),
            (-self.fp.rear_m, -self.fp.half_width_m),
        ] {
            let x = p.0 + a * c - b * s;
            let y = p.1 + a * s + b * c;
            d = d
                .min(x - MAP.x_min)
                .min(MAP.x_max - x)
                .min(y - MAP.y_min)
                .min(MAP.y_max - y);
        }
        d
    }

    /// The pose against the map edge: footprint clearance and the planner's own test.
    fn pose_in_map(&self, p: (f64, f64, f64)) -> bool {
        self.edge_clearance(p) >= POSE_CLEARANCE_M
            && self
                .cover
                .pose_free(p.0, p.1, p.2, &[], &MAP, self.margin, self.bound_margin)
    }

    /// The pose against one static obstacle: footprint clearance ≥ [`POSE_CLEARANCE_M`] and the
    /// planner's covering circles clear by its margin (the search's own start/goal test).
    fn pose_clear_of(&self, p: (f64, f64, f64), o: &Circle) -> bool {
        self.fp.circle_clearance(p.0, p.1, p.2, o.x, o.y, o.r) >= POSE_CLEARANCE_M
            && self
                .cover
                .pose_free(p.0, p.1, p.2, &[*o], &MAP, self.margin, self.bound_margin)
    }
}

/// A point drawn uniformly in the map, `inset` metres inside its edges.
fn in_map(rng: &mut Rng, inset: f64) -> (f64, f64) {
    (
        rng.uniform_in(MAP.x_min + inset, MAP.x_max - inset),
        rng.uniform_in(MAP.y_min + inset, MAP.y_max - inset),
    )
}

fn deg(d: f64) -> f64 {
    d.to_radians()
}

/// Draws start and goal: (start, goal, placement, start heading class, goal heading class).
#[allow(clippy::type_complexity)]
fn draw_poses(
    rng: &mut Rng,
    chk: &Checker,
) -> (
    (f64, f64, f64),
    (f64, f64, f64),
    &'static str,
    &'static str,
    &'static str,
) {
    loop {
        let route = rng.uniform() < 0.6;
        let (s, g) = if route {
            // About 130 m apart across the long side of the map.
            let d = rng.uniform_in(110.0, 150.0);
            let mut th = rng.uniform_in(deg(-20.0), deg(20.0));
            if rng.uniform() < 0.5 {
                th += PI;
            }
            let (hx, hy) = (0.5 * d * th.cos().abs(), 0.5 * d * th.sin().abs());
            let inset = 6.0;
            let (x0, x1) = (MAP.x_min + inset + hx, MAP.x_max - inset - hx);
            let (y0, y1) = (MAP.y_min + inset + hy, MAP.y_max - inset - hy);
            if x0 >= x1 || y0 >= y1 {
                continue;
            }
            let mx = rng.uniform_in(x0, x1);
            let my = rng.uniform_in(y0, y1);
            let (dx, dy) = (0.5 * d * th.cos(), 0.5 * d * th.sin());
            ((mx - dx, my - dy), (mx + dx, my + dy))
        } else {
            let s = in_map(rng, 6.0);
            let g = in_map(rng, 6.0);
            if (s.0 - g.0).hypot(s.1 - g.1) < 15.0 {
                continue;
            }
            (s, g)
        };
        let to_goal = (g.1 - s.1).atan2(g.0 - s.0);
        let u = rng.uniform();
        let (sh, sclass) = if !route {
            (rng.uniform_in(-PI, PI), "")
        } else if u < 0.55 {
            (to_goal + rng.uniform_in(deg(-30.0), deg(30.0)), "toward")
        } else if u < 0.70 {
            (to_goal + PI + rng.uniform_in(deg(-30.0), deg(30.0)), "away")
        } else {
            (rng.uniform_in(-PI, PI), "")
        };
        let sclass = if sclass.is_empty() {
            let off = wrap_angle(sh - to_goal).abs();
            if off <= deg(45.0) {
                "toward"
            } else if off >= deg(135.0) {
                "away"
            } else {
                "sideways"
            }
        } else {
            sclass
        };
        let u = rng.uniform();
        let (gh, gclass) = if u < 0.20 {
            (0.0, "0")
        } else if u < 0.35 {
            (FRAC_PI_2, "+90")
        } else if u < 0.50 {
            (-FRAC_PI_2, "-90")
        } else if u < 0.65 {
            (PI, "180")
        } else {
            (rng.uniform_in(-PI, PI), "uniform")
        };
        let start = (r3(s.0), r3(s.1), r6(wrap_angle(sh)));
        let goal = (r3(g.0), r3(g.1), r6(gh));
        if chk.pose_in_map(start) && chk.pose_in_map(goal) {
            return (
                start,
                goal,
                if route { "route" } else { "anywhere" },
                sclass,
                gclass,
            );
        }
    }
}

/// Overlap structure of the static obstacles: (nested pairs, other overlapping pairs, the
/// largest group of mutually connected overlapping obstacles).
fn overlap_stats(c: &[Circle]) -> (usize, usize, usize) {
    let n = c.len();
    let mut nested = 0;
    let mut overlapping = 0;
    let mut group: Vec<usize> = (0..n).collect();
    fn root(g: &mut [usize], mut i: usize) -> usize {
        while g[i] != i {
            g[i] = g[g[i]];
            i = g[i];
        }
        i
    }
    for i in 0..n {
        for j in i + 1..n {
            let d = (c[i].x - c[j].x).hypot(c[i].y - c[j].y);
            if d + c[i].r.min(c[j].r) <= c[i].r.max(c[j].r) {
                nested += 1;
            } else if d < c[i].r + c[j].r {
                overlapping += 1;
            } else {
                continue;
            }
            let (a, b) = (root(&mut group, i), root(&mut group, j));
            group[a] = b;
        }
    }
    let mut size = vec![0usize; n];
    for i in 0..n {
        let r = root(&mut group, i);
        size[r] += 1;
    }
    (nested, overlapping, size.into_iter().max().unwrap_or(0))
}

/// Distance along the start→goal segment of the point nearest to `p`, clamped to the segment,
/// and that point.
fn project(s: (f64, f64, f64), g: (f64, f64, f64), p: (f64, f64)) -> (f64, (f64, f64)) {
    let (dx, dy) = (g.0 - s.0, g.1 - s.1);
    let len = dx.hypot(dy).max(1e-9);
    let t = (((p.0 - s.0) * dx + (p.1 - s.1) * dy) / (len * len)).clamp(0.0, 1.0);
    (t * len, (s.0 + t * dx, s.1 + t * dy))
}

/// Distance from `p` along direction `phi` to the map edge inset by `inset`.
fn ray_to_edge(p: (f64, f64), phi: f64, inset: f64) -> f64 {
    let (s, c) = phi.sin_cos();
    let mut t = f64::INFINITY;
    if c > 1e-9 {
        t = t.min((MAP.x_max - inset - p.0) / c);
    } else if c < -1e-9 {
        t = t.min((MAP.x_min + inset - p.0) / c);
    }
    if s > 1e-9 {
        t = t.min((MAP.y_max - inset - p.1) / s);
    } else if s < -1e-9 {
        t = t.min((MAP.y_min + inset - p.1) / s);
    }
    t.max(0.0)
}

/// Draws one moving obstacle (see the README for the distributions); `None` when the drawn one
/// overlaps what it must not.
fn draw_mover(
    rng: &mut Rng,
    chk: &Checker,
    start: (f64, f64, f64),
    goal: (f64, f64, f64),
    statics: &[Circle],
) -> Option<Mover> {
    let model = match (rng.uniform() * 3.0) as u32 {
        0 => "constant_position",
        1 => "constant_velocity",
        _ => "coordinated_turn",
    };
    let radius = r3(rng.uniform_in(0.5, 2.0));
    let speed = rng.uniform_in(1.0, 4.0);
    let turn_rate = if model == "coordinated_turn" {
        let w = rng.uniform_in(0.02, 0.10);
        if rng.uniform() < 0.5 {
            -w
        } else {
            w
        }
    } else {
        0.0
    };
    let route_len = (goal.0 - start.0).hypot(goal.1 - start.1);
    let route_dir = (goal.1 - start.1).atan2(goal.0 - start.0);
    let t_meet = |s_along: f64| FIRST_MOVE_S + s_along / NOMINAL_SPEED_MPS;
    let k = rng.uniform_in(0.8, 1.2);
    let hide_roll = rng.uniform();
    let m = if model == "constant_position" {
        // Standing on or beside the route, appearing at a random time before the truck would
        // get there.
        let u = rng.uniform_in(0.2, 0.8);
        let lat = rng.uniform_in(-5.0, 5.0);
        let (ps, pc) = route_dir.sin_cos();
        let x = start.0 + u * route_len * pc - lat * ps;
        let y = start.1 + u * route_len * ps + lat * pc;
        let appear = rng.uniform_in(0.0, 0.5 * t_meet(u * route_len));
        Mover {
            x,
            y,
            heading: rng.uniform_in(-PI, PI),
            speed: 0.0,
            radius,
            model,
            turn_rate: 0.0,
            start_time_s: appear,
            placement: "standing",
        }
    } else {
        // Hidden: directly behind a static obstacle (radius ≥ 2.5 m, 3–25 m off the route) as
        // seen from the route point nearest to it, heading for the route just past its side.
        let candidates: Vec<&Circle> = statics
            .iter()
            .filter(|o| {
                let (along, p) = project(start, goal, (o.x, o.y));
                let off = (o.x - p.0).hypot(o.y - p.1);
                o.r >= 2.5
                    && off >= o.r + 3.0
                    && off <= o.r + 25.0
                    && along >= 0.15 * route_len
                    && along <= 0.85 * route_len
            })
            .collect();
        let pick = if hide_roll < 0.4 && !candidates.is_empty() {
            Some(candidates[(rng.uniform() * candidates.len() as f64) as usize])
        } else {
            None
        };
        let hidden = pick.and_then(|o| {
            let (_, p) = project(start, goal, (o.x, o.y));
            let po = (o.x - p.0).hypot(o.y - p.1);
            let n = ((o.x - p.0) / po, (o.y - p.1) / po);
            let a = o.r + radius + 1.0;
            let sx = o.x + n.0 * a;
            let sy = o.y + n.1 * a;
            if !(MAP.x_min + radius..=MAP.x_max - radius).contains(&sx)
                || !(MAP.y_min + radius..=MAP.y_max - radius).contains(&sy)
            {
                return None;
            }
            // Aim past the obstacle's side: the straight line from S to the aim point clears
            // the obstacle by 0.5 m where it passes its centre.
            let side = if rng.uniform() < 0.5 { 1.0 } else { -1.0 };
            let b = (o.r + radius + 0.5) * (a + po) / a;
            let aim = (p.0 - side * n.1 * b, p.1 + side * n.0 * b);
            let dist = (aim.0 - sx).hypot(aim.1 - sy);
            let (along, _) = project(start, goal, aim);
            let appear = (t_meet(along) * k - dist / speed).max(0.0);
            Some(Mover {
                x: sx,
                y: sy,
                heading: (aim.1 - sy).atan2(aim.0 - sx),
                speed,
                radius,
                model,
                turn_rate,
                start_time_s: appear,
                placement: "hidden",
            })
        });
        match hidden {
            Some(m) => m,
            None => {
                // From the map edge towards a route point P, timed to get there about when
                // the truck does.
                let u = rng.uniform_in(0.2, 0.8);
                let p = (
                    start.0 + u * (goal.0 - start.0),
                    start.1 + u * (goal.1 - start.1),
                );
                let side = if rng.uniform() < 0.5 { 1.0 } else { -1.0 };
                let phi = route_dir + side * FRAC_PI_2 + rng.uniform_in(deg(-45.0), deg(45.0));
                let edge = ray_to_edge(p, phi, radius + 0.5);
                let t_arrive = t_meet(u * route_len) * k;
                let (dist, appear) = if edge / speed <= t_arrive {
                    (edge, t_arrive - edge / speed)
                } else {
                    (speed * t_arrive, 0.0)
                };
                Mover {
                    x: p.0 + dist * phi.cos(),
                    y: p.1 + dist * phi.sin(),
                    heading: phi + PI,
                    speed,
                    radius,
                    model,
                    turn_rate,
                    start_time_s: appear,
                    placement: "edge",
                }
            }
        }
    };
    let m = Mover {
        x: r3(m.x),
        y: r3(m.y),
        heading: r6(wrap_angle(m.heading)),
        speed: r3(m.speed),
        turn_rate: r6(m.turn_rate),
        start_time_s: r3(m.start_time_s),
        ..m
    };
    if !(MAP.x_min..=MAP.x_max).contains(&m.x) || !(MAP.y_min..=MAP.y_max).contains(&m.y) {
        return None;
    }
    let fp = &chk.fp;
    if fp.circle_clearance(start.0, start.1, start.2, m.x, m.y, m.radius) < MOVER_CLEARANCE_M {
        return None;
    }
    if m.model == "constant_position"
        && fp.circle_clearance(goal.0, goal.1, goal.2, m.x, m.y, m.radius) < 2.0 * MOVER_CLEARANCE_M
    {
        return None;
    }
    Some(m)
}

/// Field `index` of seed `seed`.
fn draw_field(seed: u64, index: usize, moving: bool, chk: &Checker) -> Field {
    let mut rng = Rng::stream(seed, index as u64);
    let scenario_seed = rng.next_u64() >> 32;
    let (start, goal, placement, sclass, gclass) = draw_poses(&mut rng, chk);
    let n = 4 + (rng.uniform() * 15.0) as usize; // 4..=18
    let mut statics: Vec<Circle> = Vec::with_capacity(n);
    let mut resampled = 0u32;
    let mut dropped = 0u32;
    let route_len = (goal.0 - start.0).hypot(goal.1 - start.1);
    let (ps, pc) = (goal.1 - start.1).atan2(goal.0 - start.0).sin_cos();
    for _ in 0..n {
        let mut placed = false;
        for _ in 0..200 {
            let u = rng.uniform();
            let c = if u < 0.30 && !statics.is_empty() {
                // Attached to an earlier one: overlapping it or nested inside it.
                let j = (rng.uniform() * statics.len() as f64) as usize;
                let parent = statics[j];
                let r = rng.uniform_in(1.0, parent.r.max(1.5));
                let d = rng.uniform_in(0.0, parent.r + 0.8 * r);
                let a = rng.uniform_in(-PI, PI);
                Circle {
                    x: parent.x + d * a.cos(),
                    y: parent.y + d * a.sin(),
                    r,
                }
            } else if u < 0.55 {
                // Near the straight line from start to goal.
                let t = rng.uniform_in(0.1, 0.9);
                let lat = rng.uniform_in(-10.0, 10.0);
                Circle {
                    x: start.0 + t * route_len * pc - lat * ps,
                    y: start.1 + t * route_len * ps + lat * pc,
                    r: rng.uniform_in(1.0, 7.0),
                }
            } else {
                let (x, y) = in_map(&mut rng, 0.0);
                Circle {
                    x,
                    y,
                    r: rng.uniform_in(1.0, 7.0),
                }
            };
            let c = Circle {
                x: r3(c.x),
                y: r3(c.y),
                r: r3(c.r),
            };
            if MAP.x_min <= c.x
                && c.x <= MAP.x_max
                && MAP.y_min <= c.y
                && c.y <= MAP.y_max
                && chk.pose_clear_of(start, &c)
                && chk.pose_clear_of(goal, &c)
            {
                statics.push(c);
                placed = true;
                break;
            }
            resampled += 1;
        }
        if !placed {
            dropped += 1;
        }
    }
    let mut movers = Vec::new();
    let mut moving_dropped = 0;
    if moving {
        let m = 1 + (rng.uniform() * 3.0) as usize; // 1..=3
        for _ in 0..m {
            let mut got = None;
            for _ in 0..50 {
                if let Some(mv) = draw_mover(&mut rng, chk, start, goal, &statics) {
                    got = Some(mv);
                    break;
                }
            }
            match got {
                Some(mv) => movers.push(mv),
                None => moving_dropped += 1,
            }
        }
    }
    let (nested, overlapping, cluster) = overlap_stats(&statics);
    Field {
        name: format!("gen_{seed}_{index:04}"),
        seed: scenario_seed,
        tags: Tags {
            placement,
            start_heading: sclass,
            goal_heading: gclass,
            start_goal_distance_m: r3(route_len),
            static_obstacles: statics.len(),
            nested_pairs: nested,
            overlapping_pairs: overlapping,
            largest_cluster: cluster,
            static_resampled: resampled,
            static_dropped: dropped,
            moving: movers
                .iter()
                .map(|m| format!("{}/{}", m.model, m.placement))
                .collect(),
            moving_dropped,
        },
        start,
        goal,
        statics,
        movers,
    }
}

/// The scenario file of a field.
fn toml_text(f: &Field, command: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Generated by `{command}` (distributions: README, \"Generated fields\").\n\
         # Placement {}, start heading {}, goal heading {}; {} static obstacles ({} nested and {} \
         other overlapping pairs), {} moving.",
        f.tags.placement,
        f.tags.start_heading,
        f.tags.goal_heading,
        f.statics.len(),
        f.tags.nested_pairs,
        f.tags.overlapping_pairs,
        f.movers.len()
    );
    let _ = writeln!(s, "name = \"{}\"", f.name);
    let _ = writeln!(s, "seed = {}", f.seed);
    let _ = writeln!(s, "duration_s = {DURATION_S:.1}");
    let _ = writeln!(
        s,
        "\n[map]\nx_min = {:.1}\nx_max = {:.1}\ny_min = {:.1}\ny_max = {:.1}",
        MAP.x_min, MAP.x_max, MAP.y_min, MAP.y_max
    );
    let _ = writeln!(
        s,
        "\n[start]\nx = {:.3}\ny = {:.3}\nheading = {:.6}\nspeed = 0.0",
        f.start.0, f.start.1, f.start.2
    );
    let _ = writeln!(
        s,
        "\n[goal]\nx = {:.3}\ny = {:.3}\nheading = {:.6}\nspeed = 0.0",
        f.goal.0, f.goal.1, f.goal.2
    );
    for o in &f.statics {
        let _ = writeln!(
            s,
            "\n[[static_obstacle]]\nx = {:.3}\ny = {:.3}\nradius = {:.3}",
            o.x, o.y, o.r
        );
    }
    for m in &f.movers {
        let _ = writeln!(
            s,
            "\n[[moving_obstacle]]   # {}\nx = {:.3}\ny = {:.3}\nheading = {:.6}\nspeed = {:.3}\nradius = {:.3}\nmodel = \"{}\"\nturn_rate = {:.6}\nstart_time_s = {:.3}",
            m.placement, m.x, m.y, m.heading, m.speed, m.radius, m.model, m.turn_rate, m.start_time_s
        );
    }
    s
}

/// The feasibility label of one field.
#[derive(Debug, Clone, Serialize)]
pub struct FieldLabel {
    /// File name in the output folder.
    pub file: String,
    /// Scenario name.
    pub name: String,
    /// False when the planner's search finds no collision-free connection.
    pub feasible: bool,
    /// Why (the search's answer).
    pub reason: String,
    /// Length of the search's path [m] (None without one).
    pub search_path_m: Option<f64>,
    /// How the field was drawn.
    tags: Tags,
}

/// `fields.json`.
#[derive(Serialize)]
struct FieldsFile<'a> {
    command: String,
    count: usize,
    seed: u64,
    moving: bool,
    feasible: usize,
    infeasible: usize,
    feasibility: String,
    fields: &'a [FieldLabel],
}

/// Default parameters (the compiled-in `config/` files).
pub fn default_params() -> config::Params {
    let text = "name = \"defaults\"\nseed = 0\nduration_s = 1.0\n[map]\nx_min = 0.0\nx_max = 10.0\ny_min = 0.0\ny_max = 10.0\n[start]\nx = 1.0\ny = 1.0\nheading = 0.0\n[goal]\nx = 9.0\ny = 9.0\nheading = 0.0\n";
    config::load_scenario_str(text, "defaults")
        .expect("the compiled-in defaults load")
        .params
}

/// Writes `count` fields of `seed` into `dir` with `dir/fields.json`; returns the labels.
/// Progress goes to stderr.
pub fn write_fields(
    dir: &Path,
    count: usize,
    seed: u64,
    moving: bool,
    jobs: usize,
) -> Result<Vec<FieldLabel>, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let params = default_params();
    let chk = Checker::new(&params);
    let mv = if moving { " --moving" } else { "" };
    // The files name the seed but not the count: field i is the same for every count.
    let command = format!("truck-sim generate DIR --count N --seed {seed}{mv}");
    // fields.json does not name the folder either: the same N and S give the same bytes.
    let full_command = format!("truck-sim generate OUTDIR --count {count} --seed {seed}{mv}");
    let map = config::MapBounds {
        x_min: MAP.x_min,
        x_max: MAP.x_max,
        y_min: MAP.y_min,
        y_max: MAP.y_max,
        origin_lat: 59.1955,
        origin_lon: 17.6253,
    };
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let infeasible = AtomicUsize::new(0);
    let labels: Mutex<Vec<Option<Result<FieldLabel, String>>>> =
        Mutex::new((0..count).map(|_| None).collect());
    let t0 = Instant::now();
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    std::thread::scope(|sc| {
        for _ in 0..jobs.clamp(1, count.max(1)) {
            sc.spawn(|| {
                let mut feas = match Feasibility::new(&params, &map) {
                    Ok(f) => f,
                    Err(e) => {
                        // Mark every remaining field as failed.
                        loop {
                            let i = next.fetch_add(1, Ordering::SeqCst);
                            if i >= count {
                                return;
                            }
                            labels.lock().expect("labels")[i] =
                                Some(Err(format!("planner set-up: {e}")));
                            done.fetch_add(1, Ordering::SeqCst);
                        }
                    }
                };
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    if i >= count {
                        return;
                    }
                    let r = one_field(dir, seed, i, moving, &chk, &command, &mut feas);
                    if matches!(&r, Ok(l) if !l.feasible) {
                        infeasible.fetch_add(1, Ordering::SeqCst);
                    }
                    labels.lock().expect("labels")[i] = Some(r);
                    done.fetch_add(1, Ordering::SeqCst);
                }
            });
        }
        let mut last = Instant::now();
        loop {
            let d = done.load(Ordering::SeqCst);
            if d >= count {
                break;
            }
            if last.elapsed() >= Duration::from_secs(if tty { 1 } else { 5 }) {
                last = Instant::now();
                let line = format!(
                    "generate: {d}/{count} fields checked ({} infeasible), {:.0} s",
                    infeasible.load(Ordering::SeqCst),
                    t0.elapsed().as_secs_f64()
                );
                if tty {
                    eprint!("\r{line}");
                } else {
                    eprintln!("{line}");
                }
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    });
    if tty {
        eprint!("\r");
    }
    let mut out = Vec::with_capacity(count);
    for l in labels.into_inner().expect("labels") {
        out.push(l.expect("every field done")?);
    }
    let n_inf = out.iter().filter(|l| !l.feasible).count();
    let file = FieldsFile {
        command: full_command,
        count,
        seed,
        moving,
        feasible: count - n_inf,
        infeasible: n_inf,
        feasibility: format!(
            "the planner's hybrid A* search (warm start), footprint covering circles and margin as configured, every static obstacle and standing mover known, {FEASIBILITY_EXPANSIONS} expansions"
        ),
        fields: &out,
    };
    let json = serde_json::to_string_pretty(&file).expect("fields.json serializes");
    std::fs::write(dir.join("fields.json"), json + "\n")
        .map_err(|e| format!("cannot write {}: {e}", dir.join("fields.json").display()))?;
    eprintln!(
        "generate: wrote {count} fields to {} ({} feasible, {n_inf} infeasible) and fields.json in {:.1} s",
        dir.display(),
        count - n_inf,
        t0.elapsed().as_secs_f64()
    );
    Ok(out)
}

fn one_field(
    dir: &Path,
    seed: u64,
    index: usize,
    moving: bool,
    chk: &Checker,
    command: &str,
    feas: &mut Feasibility,
) -> Result<FieldLabel, String> {
    let f = draw_field(seed, index, moving, chk);
    let file = format!("{}.toml", f.name);
    let text = toml_text(&f, command);
    // Every file is checked by the same loader the run uses before it is written.
    let loaded = config::load_scenario_str(&text, &file)
        .map_err(|e| format!("generated {file} is not a valid scenario (a generator bug): {e}"))?;
    std::fs::write(dir.join(&file), &text)
        .map_err(|e| format!("cannot write {}: {e}", dir.join(&file).display()))?;
    let (mut feasible, mut reason, len) = feas.check(&loaded);
    if feasible {
        if let Some(r) = mover_reaches_the_start(&loaded) {
            feasible = false;
            reason = r;
        }
    }
    Ok(FieldLabel {
        file,
        name: f.name,
        feasible,
        reason,
        search_path_m: len,
        tags: f.tags,
    })
}

/// `truck-sim generate OUTDIR --count N --seed S [--moving] [--jobs J]`.
pub fn command(args: &crate::cli::GenerateArgs) -> i32 {
    let dir = &args.dir;
    let (count, seed) = (args.count, args.seed);
    let jobs = args.jobs.unwrap_or_else(default_jobs).max(1);
    let others = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(Result::ok)
                .filter(|e| {
                    let n = e.file_name().to_string_lossy().into_owned();
                    n.ends_with(".toml")
                        && !(n.starts_with(&format!("gen_{seed}_"))
                            && n["gen_".len() + seed.to_string().len() + 1..]
                                .trim_end_matches(".toml")
                                .parse::<usize>()
                                .is_ok_and(|i| i < count))
                })
                .count()
        })
        .unwrap_or(0);
    match write_fields(dir, count, seed, args.moving, jobs) {
        Ok(_) => {
            if others > 0 {
                eprintln!(
                    "generate: warning: {} holds {others} other .toml files; `truck-sim campaign {}` would run them too",
                    dir.display(),
                    dir.display()
                );
            }
            0
        }
        Err(e) => {
            eprintln!("truck-sim: {e}");
            1
        }
    }
}

/// Default parallelism: the number of cores.
pub fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

#[cfg(test)]
mod tests;
