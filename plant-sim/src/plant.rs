//! The plant as the plant-sim process drives it: one call per control tick integrates the truck
//! model (2.3) over one control period with fixed-step RK4 sub-steps, moves the world (3.7),
//! checks the truck footprint against every obstacle at every sub-step, and writes the period's
//! sensor samples (2.2) into the tick's [`SensorFrame`].
//!
//! # Time line
//! Control tick `k` is at `t_k = k · period` (`period = controller.period_ns()`). Tick 0 is the
//! start; [`Plant::initial_frame`] gives its frame (the samples taken at t = 0) before any
//! command exists. Each [`Plant::advance`] integrates `(t_{k−1}, t_k]` with the command that
//! answered tick `k − 1` held constant (zero-order hold) and returns the frame of tick `k`.
//!
//! # No fresh command
//! `advance(None, ..)`, or a command with a non-finite field, is treated as a missing command:
//! the ECUs perform a controlled stop. From the first missing command on, vRef ramps from the
//! truck's current speed towards 0 at `vehicle.ecu_stop_decel_mps2`, the brake demand is
//! `vehicle.ecu_stop_brake_mps2`, and the curvature demand of the last good command is held.
//! The next good command ends the stop. Missing commands are counted in
//! [`Truth::stale_commands`].
//!
//! # Outcome
//! Collision as soon as the footprint's clearance to any active obstacle is negative at any
//! sub-step; else goal reached when, at the end of a tick, the true position is within
//! `controller.goal.position_m` of the goal, the heading within `goal.heading_rad`, and
//! `|v − goal speed| < goal.speed_mps`; else timeout when the sim time has reached
//! `duration_s`; else running. No path comes right after collision: when the controller
//! declared it (a command with mode [`ActuationMode::NoPath`]: the planner found no path after
//! the controller's retries), the run ends with outcome no path. The first outcome other than running is kept (latched). A
//! period is always integrated to its end (the outcome is reported at tick granularity; the
//! clearance and collision counters see every sub-step).
//!
//! # At fault
//! Each collision event is also judged by nuPlan's at-fault rule: it is *not* at fault when the
//! obstacle is a moving one and the truck had stood still (|v| ≤ [`STANDSTILL_SPEED_MPS`] at
//! every sub-step) for at least [`STANDSTILL_MIN_S`] when the contact began; every other
//! collision (every one with a static obstacle, every one while driving) is at fault
//! ([`Truth::collisions_at_fault`]).
//!
//! # Memory allocation
//! Everything is allocated in [`Plant::new`] (fixed-size arrays only); `advance`,
//! `initial_frame` and `fill_truth` allocate nothing.

use crate::model::{Inputs, Powertrain, TruckModel};
use crate::sensors::{RateTooHigh, SensorStats, Sensors};
use crate::world::World;
use config::{Goal, Params, Scenario};
use ipc_types::geometry::{wrap_angle, Footprint};
use ipc_types::{
    Actuation, ActuationMode, CollisionInfo, Header, Outcome, SensorFrame, Source, TruckState,
    Truth, MAX_WORLD_OBSTACLES, STANDSTILL_MIN_S, STANDSTILL_SPEED_MPS,
};

/// Longest integration sub-step [ns] (200 Hz, issue 2).
pub const MAX_SUBSTEP_NS: u64 = 5_000_000;
/// Preferred integration sub-step [ns] (1 kHz).
pub const DEFAULT_SUBSTEP_NS: u64 = 1_000_000;

/// Why a plant could not be built.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlantInitError {
    /// More obstacles than the world holds.
    #[error("scenario has {count} obstacles; the plant holds at most {max}")]
    TooManyObstacles {
        /// Obstacles in the scenario.
        count: usize,
        /// [`MAX_WORLD_OBSTACLES`].
        max: usize,
    },
    /// A sensor rate gives more samples per control period than the frame holds.
    #[error("{sensor}: up to {per_period} samples per control period, the sensor frame holds {capacity}; lower the rate or raise controller.rate_hz")]
    SensorRate {
        /// Parameter name.
        sensor: &'static str,
        /// Samples per period at this rate.
        per_period: u64,
        /// Frame slots.
        capacity: u64,
    },
    /// The sub-step count does not divide the period or gives less than 200 Hz.
    #[error("controller period {period_ns} ns in {substeps} sub-steps: the sub-steps must divide the period exactly and be at most {MAX_SUBSTEP_NS} ns (200 Hz)")]
    Substeps {
        /// Control period [ns].
        period_ns: u64,
        /// Requested sub-steps.
        substeps: u32,
    },
}

impl From<RateTooHigh> for PlantInitError {
    fn from(e: RateTooHigh) -> Self {
        PlantInitError::SensorRate {
            sensor: e.sensor,
            per_period: e.per_period,
            capacity: e.capacity,
        }
    }
}

/// Distance of the truth from the goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalError {
    /// Position error [m].
    pub position_m: f64,
    /// Heading error magnitude [rad].
    pub heading_rad: f64,
    /// Speed error magnitude [m/s].
    pub speed_mps: f64,
}

/// The whole plant of one run: truck, world, sensors, evaluation counters.
#[derive(Debug, Clone)]
pub struct Plant {
    model: TruckModel,
    state: TruckState,
    world: World,
    sensors: Sensors,
    footprint: Footprint,
    goal: Goal,
    tol_position: f64,
    tol_heading: f64,
    tol_speed: f64,
    stop_decel: f64,
    stop_brake: f64,
    period_ns: u64,
    substeps: u32,
    h_ns: u64,
    duration_ns: u64,
    t_ns: u64,
    tick: u64,
    last_good: Inputs,
    stopping: bool,
    stop_vref: f64,
    /// Smallest footprint clearance so far by obstacle kind, `[static, moving]` [m].
    min_clearance_kind: [f64; 2],
    path_length: f64,
    collisions: u32,
    collisions_at_fault: u32,
    /// Sim time since which |v| ≤ [`STANDSTILL_SPEED_MPS`] at every sub-step [ns], if it is.
    still_since_ns: Option<u64>,
    in_collision: [bool; MAX_WORLD_OBSTACLES],
    collided: bool,
    /// The controller declared no path (mode `NoPath`).
    no_path: bool,
    /// The first collision.
    first_collision: CollisionInfo,
    outcome: Outcome,
    stale_commands: u32,
    initial_done: bool,
}

impl Plant {
    /// The plant of `scenario` with the default sub-step: the smallest number of sub-steps of at
    /// most 1 ms that divides the control period exactly (20 ms → 20 sub-steps of 1 ms).
    pub fn new(scenario: &Scenario, params: &Params) -> Result<Self, PlantInitError> {
        let period = params.controller.period_ns().max(1);
        let mut n = period.div_ceil(DEFAULT_SUBSTEP_NS).max(1);
        while (period / n) * n != period {
            n += 1;
        }
        let n = u32::try_from(n).map_err(|_| PlantInitError::Substeps {
            period_ns: period,
            substeps: u32::MAX,
        })?;
        Self::with_substeps(scenario, params, n)
    }

    /// The plant of `scenario` with `substeps` RK4 sub-steps per control period (must divide
    /// the period in ns exactly and give sub-steps of at most [`MAX_SUBSTEP_NS`]).
    pub fn with_substeps(
        scenario: &Scenario,
        params: &Params,
        substeps: u32,
    ) -> Result<Self, PlantInitError> {
        let period_ns = params.controller.period_ns().max(1);
        if substeps == 0
            || (period_ns / substeps as u64) * substeps as u64 != period_ns
            || period_ns / substeps as u64 > MAX_SUBSTEP_NS
        {
            return Err(PlantInitError::Substeps {
                period_ns,
                substeps,
            });
        }
        let world = World::new(scenario).map_err(|e| PlantInitError::TooManyObstacles {
            count: e.count,
            max: MAX_WORLD_OBSTACLES,
        })?;
        let sensors = Sensors::new(
            &params.sensors,
            scenario.map.frame(),
            scenario.seed,
            period_ns,
        )?;
        let vp = &params.vehicle;
        let model = TruckModel::new(vp);
        let s = &scenario.start;
        let v0 = s.speed.clamp(vp.min_speed_mps, vp.max_speed_mps);
        // A truck that starts moving starts cruising: the integrator holds the steady force.
        let e_i = if v0 != 0.0 && vp.k_i > 0.0 {
            let g_sin = vp.gravity_mps2 * vp.road_slope_rad.sin();
            let air = 0.5 * vp.c_w * vp.front_area_m2 * vp.air_density_kgpm3 / vp.mass_kg;
            (v0.signum() * (vp.c_r1 + vp.c_r2 * v0 * v0) + air * v0 * v0.abs() + g_sin) / vp.k_i
        } else {
            0.0
        };
        let state = TruckState {
            x: s.x,
            y: s.y,
            v: v0,
            psi: wrap_angle(s.heading),
            c: 0.0,
            e_i,
            f_brake: 0.0,
        };
        let g = &params.controller.goal;
        let mut p = Self {
            model,
            state,
            world,
            sensors,
            footprint: vp.footprint(),
            goal: scenario.goal,
            tol_position: g.position_m,
            tol_heading: g.heading_rad,
            tol_speed: g.speed_mps,
            stop_decel: vp.ecu_stop_decel_mps2,
            stop_brake: vp.ecu_stop_brake_mps2,
            period_ns,
            substeps,
            h_ns: period_ns / substeps as u64,
            duration_ns: (scenario.duration_s.max(0.0) * 1e9).round() as u64,
            t_ns: 0,
            tick: 0,
            last_good: Inputs {
                vref: v0,
                ..Inputs::default()
            },
            stopping: false,
            stop_vref: 0.0,
            min_clearance_kind: [f64::INFINITY; 2],
            path_length: 0.0,
            collisions: 0,
            collisions_at_fault: 0,
            still_since_ns: None,
            in_collision: [false; MAX_WORLD_OBSTACLES],
            collided: false,
            no_path: false,
            first_collision: CollisionInfo::default(),
            outcome: Outcome::Running,
            stale_commands: 0,
            initial_done: false,
        };
        p.check_clearance();
        Ok(p)
    }

    /// Writes the frame of tick 0 (the samples taken at t = 0, before any command) into
    /// `frame`. Call it at most once, before the first [`Plant::advance`]; later calls (or
    /// calls after `advance`) write an empty frame of the current tick.
    pub fn initial_frame(&mut self, frame: &mut SensorFrame) {
        *frame = SensorFrame::default();
        if !self.initial_done && self.tick == 0 {
            let u = self.last_good;
            self.sensors.collect(
                0,
                0,
                &self.state,
                &self.state,
                &self.model,
                &u,
                &self.world,
                frame,
            );
        }
        self.initial_done = true;
        frame.header = Header::new(Source::PlantSim, self.tick, self.t_ns);
        frame.tick = self.tick;
    }

    /// Integrates one control period with `cmd` held (or a controlled stop when `cmd` is
    /// `None` or not finite, see the module doc), writes the period's sensor samples into
    /// `frame` (overwritten whole; `frame.tick` is the new tick), and returns the outcome so
    /// far. `frame.end_of_run` is set when the outcome is not [`Outcome::Running`].
    pub fn advance(&mut self, cmd: Option<&Actuation>, frame: &mut SensorFrame) -> Outcome {
        if !self.initial_done {
            self.sensors.skip_initial();
            self.initial_done = true;
        }
        let good = cmd.filter(|c| {
            c.vref_mps.is_finite()
                && c.brake_demand_mps2.is_finite()
                && c.curvature_demand_1pm.is_finite()
        });
        if good.is_some_and(|c| c.mode == ActuationMode::NoPath) {
            // The controller gave up: no path after its retries (it holds the truck still).
            self.no_path = true;
        }
        match good {
            Some(c) => {
                self.stopping = false;
                self.last_good = self.model.clamp_inputs(&Inputs {
                    vref: c.vref_mps,
                    brake_demand: c.brake_demand_mps2,
                    curvature_demand: c.curvature_demand_1pm,
                    powertrain: Powertrain::CruiseControl,
                });
            }
            None => {
                self.stale_commands = self.stale_commands.saturating_add(1);
                if !self.stopping {
                    self.stopping = true;
                    self.stop_vref = self.state.v;
                }
            }
        }

        *frame = SensorFrame::default();
        let h_s = self.h_ns as f64 * 1e-9;
        for _ in 0..self.substeps {
            let u = if self.stopping {
                let dv = self.stop_decel * h_s;
                self.stop_vref = if self.stop_vref > 0.0 {
                    (self.stop_vref - dv).max(0.0)
                } else {
                    (self.stop_vref + dv).min(0.0)
                };
                Inputs {
                    vref: self.stop_vref,
                    brake_demand: self.stop_brake,
                    curvature_demand: self.last_good.curvature_demand,
                    powertrain: Powertrain::CruiseControl,
                }
            } else {
                self.last_good
            };
            let prev = self.state;
            let mut next = self.model.rk4_step(&prev, &u, h_s);
            next.psi = wrap_angle(next.psi);
            self.state = next;
            let t0 = self.t_ns;
            self.t_ns += self.h_ns;
            self.world.set_time(self.t_ns as f64 * 1e-9);
            self.path_length += (next.x - prev.x).hypot(next.y - prev.y);
            self.check_clearance();
            self.sensors.collect(
                t0,
                self.t_ns,
                &prev,
                &next,
                &self.model,
                &u,
                &self.world,
                frame,
            );
        }
        self.tick += 1;
        frame.header = Header::new(Source::PlantSim, self.tick, self.t_ns);
        frame.tick = self.tick;

        if self.outcome == Outcome::Running {
            self.outcome = if self.collided {
                Outcome::Collision
            } else if self.no_path {
                Outcome::NoPath
            } else if self.at_goal() {
                Outcome::GoalReached
            } else if self.t_ns >= self.duration_ns {
                Outcome::Timeout
            } else {
                Outcome::Running
            };
        }
        frame.end_of_run = self.outcome != Outcome::Running;
        self.outcome
    }

    fn check_clearance(&mut self) {
        let s = &self.state;
        if s.v.abs() > STANDSTILL_SPEED_MPS {
            self.still_since_ns = None;
        } else if self.still_since_ns.is_none() {
            self.still_since_ns = Some(self.t_ns);
        }
        let standing = self
            .still_since_ns
            .is_some_and(|t0| (self.t_ns - t0) as f64 * 1e-9 >= STANDSTILL_MIN_S - 1e-9);
        for (i, o) in self.world.states().iter().enumerate() {
            if !o.active {
                self.in_collision[i] = false;
                continue;
            }
            let d = self
                .footprint
                .circle_clearance(s.x, s.y, s.psi, o.x, o.y, o.radius);
            let k = usize::from(self.world.is_moving(i));
            self.min_clearance_kind[k] = self.min_clearance_kind[k].min(d);
            let hit = d < 0.0;
            if hit && !self.in_collision[i] {
                self.collisions = self.collisions.saturating_add(1);
                let at_fault = !(standing && self.world.is_moving(i));
                if at_fault {
                    self.collisions_at_fault = self.collisions_at_fault.saturating_add(1);
                }
                if !self.first_collision.valid {
                    self.first_collision = CollisionInfo {
                        t_ns: self.t_ns,
                        obstacle: i as u32,
                        moving: self.world.is_moving(i),
                        at_fault,
                        valid: true,
                        x: s.x,
                        y: s.y,
                        heading: s.psi,
                        speed: s.v,
                        obstacle_x: o.x,
                        obstacle_y: o.y,
                        obstacle_radius: o.radius,
                    };
                }
                self.collided = true;
            }
            self.in_collision[i] = hit;
        }
    }

    fn at_goal(&self) -> bool {
        let e = self.goal_error();
        e.position_m <= self.tol_position
            && e.heading_rad <= self.tol_heading
            && e.speed_mps < self.tol_speed
    }

    /// The truth's distance from the goal now.
    pub fn goal_error(&self) -> GoalError {
        let s = &self.state;
        GoalError {
            position_m: (s.x - self.goal.x).hypot(s.y - self.goal.y),
            heading_rad: wrap_angle(s.psi - self.goal.heading).abs(),
            speed_mps: (s.v - self.goal.speed).abs(),
        }
    }

    /// Writes the truth at the current tick into `truth` (overwritten whole).
    pub fn fill_truth(&self, truth: &mut Truth) {
        truth.header = Header::new(Source::PlantSim, self.tick, self.t_ns);
        truth.tick = self.tick;
        truth.truck = self.state;
        truth.min_clearance_m = self.min_clearance_m();
        truth.min_clearance_static_m = self.min_clearance_kind[0];
        truth.min_clearance_moving_m = self.min_clearance_kind[1];
        truth.path_length_m = self.path_length;
        truth.collisions = self.collisions;
        truth.first_collision = self.first_collision;
        truth.collisions_at_fault = self.collisions_at_fault;
        truth.outcome = self.outcome;
        truth.stale_commands = self.stale_commands;
        let n = self.world.fill_truth(&mut truth.obstacles);
        for o in truth.obstacles.iter_mut().skip(n) {
            *o = Default::default();
        }
        truth.obstacle_count = n as u32;
    }

    /// Sim time of the current tick [ns].
    pub fn sim_time_ns(&self) -> u64 {
        self.t_ns
    }

    /// Ticks advanced so far (the current tick number).
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Control period [ns].
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// RK4 sub-steps per control period.
    pub fn substeps(&self) -> u32 {
        self.substeps
    }

    /// The true truck state.
    pub fn state(&self) -> &TruckState {
        &self.state
    }

    /// The truck model in use.
    pub fn model(&self) -> &TruckModel {
        &self.model
    }

    /// The world at the current time.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Outcome so far.
    pub fn outcome(&self) -> Outcome {
        self.outcome
    }

    /// Smallest footprint clearance so far, over every sub-step [m].
    pub fn min_clearance_m(&self) -> f64 {
        self.min_clearance_kind[0].min(self.min_clearance_kind[1])
    }

    /// Smallest footprint clearance so far to a static obstacle, over every sub-step [m]
    /// (infinite without one).
    pub fn min_clearance_static_m(&self) -> f64 {
        self.min_clearance_kind[0]
    }

    /// Smallest footprint clearance so far to a moving obstacle, over every sub-step [m]
    /// (infinite without one).
    pub fn min_clearance_moving_m(&self) -> f64 {
        self.min_clearance_kind[1]
    }

    /// Length of the true path so far [m].
    pub fn path_length_m(&self) -> f64 {
        self.path_length
    }

    /// Collision events so far (an obstacle starting to overlap the footprint).
    pub fn collisions(&self) -> u32 {
        self.collisions
    }

    /// Of those, the ones the truck is at fault for (see the module doc, "At fault").
    pub fn collisions_at_fault(&self) -> u32 {
        self.collisions_at_fault
    }

    /// Ticks without a usable command so far.
    pub fn stale_commands(&self) -> u32 {
        self.stale_commands
    }

    /// Sensor production counters.
    pub fn sensor_stats(&self) -> SensorStats {
        self.sensors.stats()
    }
}
