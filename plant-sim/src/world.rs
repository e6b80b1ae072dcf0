//! The plant's world: static circular obstacles and moving circular obstacles under the three
//! motion models of section 3.7 (constant position 3.7.1, constant speed 3.7.2, coordinated
//! turn with polar velocity 3.7.3).
//!
//! Positions are evaluated in closed form from the absolute sim time (no accumulated
//! integration error, any time can be asked for): a moving obstacle appears at its scenario
//! position `(x, y, heading)` at `start_time_s` and moves from there; before that it is not in
//! the world (`active == false`: invisible to the radar and never collides). Static obstacles
//! are always active. Identifiers follow the scenario: static obstacles first, then the moving
//! ones, in file order.

use config::{ObstacleModel, Scenario};
use ipc_types::{MotionModel, ObstacleTruth, MAX_WORLD_OBSTACLES};

/// One obstacle as the scenario gives it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ObstacleSpec {
    /// X at appearance [m].
    pub x: f64,
    /// Y at appearance [m].
    pub y: f64,
    /// Heading of motion at appearance [rad].
    pub heading: f64,
    /// Speed [m/s] (ignored for constant position).
    pub speed: f64,
    /// Radius [m].
    pub radius: f64,
    /// Turn rate ω [rad/s] (coordinated turn only).
    pub turn_rate: f64,
    /// Time of appearance [s].
    pub start_time_s: f64,
    /// Motion model (3.7).
    pub model: MotionModel,
    /// False for a static obstacle.
    pub moving: bool,
}

/// An obstacle's state at one time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ObstacleState {
    /// X [m].
    pub x: f64,
    /// Y [m].
    pub y: f64,
    /// Heading of motion [rad].
    pub heading: f64,
    /// Speed [m/s].
    pub speed: f64,
    /// Velocity X [m/s].
    pub vx: f64,
    /// Velocity Y [m/s].
    pub vy: f64,
    /// Radius [m].
    pub radius: f64,
    /// In the world at this time.
    pub active: bool,
}

/// `sin(z) / z`, accurate near 0.
fn sinc(z: f64) -> f64 {
    if z.abs() < 1e-4 {
        1.0 - z * z / 6.0
    } else {
        z.sin() / z
    }
}

impl ObstacleSpec {
    /// The state at sim time `t_s` [s], in closed form:
    /// - (3.11) constant position: `(x, y)` fixed, speed 0;
    /// - (3.12) constant speed: `X = x + v τ cos ψ`, `Y = y + v τ sin ψ`;
    /// - (3.13) coordinated turn: `ψ(τ) = ψ + ω τ`, and the chord
    ///   `ΔX = v τ sinc(ωτ/2) cos(ψ + ωτ/2)`, `ΔY = v τ sinc(ωτ/2) sin(ψ + ωτ/2)`
    ///   (the same as `(v/ω)(sin ψ(τ) − sin ψ)`, `−(v/ω)(cos ψ(τ) − cos ψ)`, but well-behaved as
    ///   ω → 0), i.e. a circle of radius `v / |ω|`;
    ///
    /// with `τ = t − start_time_s`.
    pub fn state_at(&self, t_s: f64) -> ObstacleState {
        let active = !self.moving || t_s >= self.start_time_s;
        let tau = (t_s - self.start_time_s).max(0.0);
        let (x, y, heading, speed) = match (self.moving, self.model) {
            (false, _) | (true, MotionModel::ConstantPosition) => {
                (self.x, self.y, self.heading, 0.0)
            }
            (true, MotionModel::ConstantVelocity) => {
                let (s, c) = self.heading.sin_cos();
                let d = self.speed * tau;
                (self.x + d * c, self.y + d * s, self.heading, self.speed)
            }
            (true, MotionModel::CoordinatedTurn) => {
                let half = 0.5 * self.turn_rate * tau;
                let chord = self.speed * tau * sinc(half);
                let (s, c) = (self.heading + half).sin_cos();
                (
                    self.x + chord * c,
                    self.y + chord * s,
                    ipc_types::geometry::wrap_angle(self.heading + self.turn_rate * tau),
                    self.speed,
                )
            }
        };
        let (s, c) = heading.sin_cos();
        ObstacleState {
            x,
            y,
            heading,
            speed,
            vx: speed * c,
            vy: speed * s,
            radius: self.radius,
            active,
        }
    }
}

/// Scenario has more obstacles than [`MAX_WORLD_OBSTACLES`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TooManyObstacles {
    /// Obstacles in the scenario.
    pub count: usize,
}

/// Every obstacle of the run, held in a fixed-size array, with their states at the current time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct World {
    specs: [ObstacleSpec; MAX_WORLD_OBSTACLES],
    states: [ObstacleState; MAX_WORLD_OBSTACLES],
    count: usize,
    time_s: f64,
}

impl World {
    /// The world of `scenario` at t = 0.
    pub fn new(scenario: &Scenario) -> Result<Self, TooManyObstacles> {
        let count = scenario.static_obstacles.len() + scenario.moving_obstacles.len();
        if count > MAX_WORLD_OBSTACLES {
            return Err(TooManyObstacles { count });
        }
        let mut specs = [ObstacleSpec::default(); MAX_WORLD_OBSTACLES];
        let statics = scenario.static_obstacles.iter().map(|o| ObstacleSpec {
            x: o.x,
            y: o.y,
            radius: o.radius,
            model: MotionModel::ConstantPosition,
            moving: false,
            ..Default::default()
        });
        let movers = scenario.moving_obstacles.iter().map(|o| ObstacleSpec {
            x: o.x,
            y: o.y,
            heading: o.heading,
            speed: o.speed,
            radius: o.radius,
            turn_rate: o.turn_rate,
            start_time_s: o.start_time_s,
            model: match o.model {
                ObstacleModel::ConstantPosition => MotionModel::ConstantPosition,
                ObstacleModel::ConstantVelocity => MotionModel::ConstantVelocity,
                ObstacleModel::CoordinatedTurn => MotionModel::CoordinatedTurn,
            },
            moving: true,
        });
        for (slot, spec) in specs.iter_mut().zip(statics.chain(movers)) {
            *slot = spec;
        }
        let mut w = Self {
            specs,
            states: [ObstacleState::default(); MAX_WORLD_OBSTACLES],
            count,
            time_s: 0.0,
        };
        w.set_time(0.0);
        Ok(w)
    }

    /// Moves every obstacle to sim time `t_s` (closed form, see [`ObstacleSpec::state_at`]).
    pub fn set_time(&mut self, t_s: f64) {
        self.time_s = t_s;
        for i in 0..self.count {
            self.states[i] = self.specs[i].state_at(t_s);
        }
    }

    /// The time of [`World::states`] [s].
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// The obstacles as the scenario gives them.
    pub fn specs(&self) -> &[ObstacleSpec] {
        &self.specs[..self.count]
    }

    /// The obstacles' states at [`World::time_s`], indexed like [`World::specs`].
    pub fn states(&self) -> &[ObstacleState] {
        &self.states[..self.count]
    }

    /// True when obstacle `i` (an index into [`World::states`]) is a moving one.
    pub fn is_moving(&self, i: usize) -> bool {
        self.specs[i].moving
    }

    /// Number of obstacles.
    pub fn len(&self) -> usize {
        self.count
    }

    /// True when the world has no obstacles.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Writes the current truth of every obstacle into `out` (at most `out.len()`); returns the
    /// number written.
    pub fn fill_truth(&self, out: &mut [ObstacleTruth]) -> usize {
        let n = self.count.min(out.len());
        for (i, o) in out.iter_mut().enumerate().take(n) {
            let s = &self.states[i];
            *o = ObstacleTruth {
                x: s.x,
                y: s.y,
                heading: s.heading,
                speed: s.speed,
                radius: s.radius,
                id: i as u32,
                moving: self.specs[i].moving,
                active: s.active,
            };
        }
        n
    }
}
