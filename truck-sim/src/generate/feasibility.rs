//! The feasibility label of a generated field (`fields.json`'s `feasible` and `reason`): the
//! planner's own hybrid A* search from start to goal over every static obstacle and standing
//! mover, with the configured margin and, when that fails, with none (to tell a blocked field
//! from gaps narrower than the margin); and whether a moving obstacle runs into the truck
//! standing at its start before it can react.

use super::{r3, FEASIBILITY_DEADLINE_S, FEASIBILITY_EXPANSIONS};
use ipc_types::msg::Pose;
use planner::collision::Circle;
use planner::search::SearchError;
use planner::HighLevelPlanner;
use std::time::{Duration, Instant};

/// Two planners for the feasibility search: the configured margin, and none.
pub(super) struct Feasibility {
    with_margin: HighLevelPlanner,
    no_margin: HighLevelPlanner,
    margin: f64,
}

impl Feasibility {
    pub(super) fn new(params: &config::Params, map: &config::MapBounds) -> Result<Self, String> {
        let mut p = params.clone();
        p.planner.max_expansions = FEASIBILITY_EXPANSIONS;
        let with_margin = HighLevelPlanner::new(&p, map).map_err(|e| e.to_string())?;
        p.planner.margin_m = 0.0;
        p.planner.accept_clearance_m = 0.0;
        let no_margin = HighLevelPlanner::new(&p, map).map_err(|e| e.to_string())?;
        Ok(Self {
            with_margin,
            no_margin,
            margin: params.planner.margin_m,
        })
    }

    /// The hybrid A* search of the planner's warm start from start to goal over every static
    /// obstacle and every standing (constant-position) mover.
    pub(super) fn check(&mut self, l: &config::Loaded) -> (bool, String, Option<f64>) {
        let s = &l.scenario;
        let mut obs: Vec<Circle> = s
            .static_obstacles
            .iter()
            .map(|o| Circle {
                x: o.x,
                y: o.y,
                r: o.radius,
            })
            .collect();
        obs.extend(
            s.moving_obstacles
                .iter()
                .filter(|m| m.model == config::ObstacleModel::ConstantPosition)
                .map(|m| Circle {
                    x: m.x,
                    y: m.y,
                    r: m.radius,
                }),
        );
        let start = Pose {
            x: s.start.x,
            y: s.start.y,
            heading: s.start.heading,
            speed: s.start.speed,
        };
        let goal = Pose {
            x: s.goal.x,
            y: s.goal.y,
            heading: s.goal.heading,
            speed: s.goal.speed,
        };
        let deadline = || Instant::now() + Duration::from_secs_f64(FEASIBILITY_DEADLINE_S);
        let length = |t: &[planner::warm::TimedSample]| {
            t.windows(2)
                .map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y))
                .sum::<f64>()
        };
        let what = |e: SearchError| match e {
            SearchError::StartBlocked => "the start pose is blocked",
            SearchError::GoalBlocked => "the goal pose is blocked",
            SearchError::NotFound => "no path",
            SearchError::StartWedged => "no way out of the start pose",
            SearchError::OutOfTime => "undecided (out of time)",
        };
        match self
            .with_margin
            .warm_start(&start, 0.0, &goal, &obs, 1.0, None, deadline())
        {
            Ok((_, timed)) => {
                let len = r3(length(&timed));
                (
                    true,
                    format!(
                        "hybrid A* path of {len:.1} m with the planner's {} m margin",
                        self.margin
                    ),
                    Some(len),
                )
            }
            Err(e) => {
                let first = format!(
                    "{} with the planner's {} m margin ({} expansions, {} s)",
                    what(e),
                    self.margin,
                    FEASIBILITY_EXPANSIONS,
                    FEASIBILITY_DEADLINE_S
                );
                let second = match self
                    .no_margin
                    .warm_start(&start, 0.0, &goal, &obs, 1.0, None, deadline())
                {
                    Ok((_, timed)) => format!(
                        "a path of {:.1} m exists with no margin: the gaps are narrower than the margin",
                        length(&timed)
                    ),
                    Err(e2) => format!("{} with no margin either", what(e2)),
                };
                (false, format!("{first}; {second}"), None)
            }
        }
    }
}

/// A moving obstacle whose motion reaches the truck's footprint at its start pose within this
/// long makes a field infeasible: the truck stands still for its first ~1.2 s (position
/// estimate), its tracks need about 1 s of detections, and no controller acts sooner [s].
pub const START_REACTION_S: f64 = 2.0;

/// The reason a field is infeasible because a moving obstacle runs into the standing truck at
/// its start within [`START_REACTION_S`] (`None` when none does).
pub(super) fn mover_reaches_the_start(l: &config::Loaded) -> Option<String> {
    let world = plant_sim::world::World::new(&l.scenario).ok()?;
    let fp = l.params.vehicle.footprint();
    let st = &l.scenario.start;
    let steps = (START_REACTION_S / 0.01).round() as usize;
    for (i, spec) in world.specs().iter().enumerate().filter(|(_, s)| s.moving) {
        for k in 0..=steps {
            let t = k as f64 * 0.01;
            let o = spec.state_at(t);
            if o.active && fp.circle_clearance(st.x, st.y, st.heading, o.x, o.y, o.radius) < 0.0 {
                return Some(format!(
                    "moving obstacle {i} runs into the truck standing at its start at t = {t:.2} s, \
                     before it can react ({START_REACTION_S} s)"
                ));
            }
        }
    }
    None
}
