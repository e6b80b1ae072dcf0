//! A recorded run replayed through a `ControllerCore` with a shadow `LowLevelMpc` stepped beside
//! it (`qp_peers`, `examples/qp_trace`). The core keeps its MPC to itself, so the shadow gets
//! exactly the core's inputs every tick it drives: the estimate, map and tracks the tick wrote
//! into its `ControllerState`, the followed path, the take-over seed and the supervisor's
//! overrides. With the same settings its output is the core's, bit for bit, so its `qp()` is the
//! QP the controller solved.
use crate::common::Recording;
use controller::mpc::{LowLevelMpc, MpcInput, MpcOutput};
use controller::tick::{ControllerCore, TickOutput};
use ipc_types::{Actuation, SupervisorReason};

/// The replay of one [`Recording`].
pub struct ShadowReplay<'a> {
    rec: &'a Recording,
    core: ControllerCore,
    /// The shadow MPC (its settings may be changed before the first tick).
    pub shadow: LowLevelMpc,
    out: Box<TickOutput>,
    sout: Box<MpcOutput>,
    engaged: bool,
    next_frame: usize,
    next_answer: usize,
}

/// One replayed tick.
pub struct ShadowTick<'a> {
    pub tick: u64,
    /// The core's MPC output; `None` on a tick the MPC did not drive (then `shadow` is stale).
    pub core: Option<&'a MpcOutput>,
    pub shadow: &'a MpcOutput,
    pub shadow_mpc: &'a LowLevelMpc,
}

impl<'a> ShadowReplay<'a> {
    pub fn new(rec: &'a Recording) -> Self {
        Self {
            rec,
            core: ControllerCore::new(&rec.loaded, true).expect("controller"),
            shadow: LowLevelMpc::new(&rec.loaded.params).expect("mpc"),
            out: Box::default(),
            sout: Box::default(),
            engaged: false,
            next_frame: 0,
            next_answer: 0,
        }
    }

    /// Replays the next recorded frame; `None` after the last.
    pub fn next_tick(&mut self) -> Option<ShadowTick<'_>> {
        let f = self.rec.frames.get(self.next_frame)?;
        self.next_frame += 1;
        self.core.step(f, &mut self.out);
        let driven = self.core.mpc_output().is_some();
        if driven {
            let st = &self.out.state;
            if !self.engaged {
                // The core's take-over seed (`ControllerCore::follow`).
                let seed = Actuation {
                    vref_mps: st.estimate.pose.speed,
                    curvature_demand_1pm: st.estimate.curvature,
                    ..Default::default()
                };
                self.shadow.set_last_command(&seed, 0.0, 0.0);
                self.engaged = true;
            }
            let inp = MpcInput {
                estimate: st.estimate,
                path: &self.core.path().msg,
                map: &st.map,
                tracks: &st.tracks,
                tick: f.tick,
                time_s: f.header.sim_time_ns as f64 * 1e-9,
            };
            self.shadow.step(&inp, &mut self.sout);
        } else {
            self.engaged = false;
        }
        if self.out.state.supervisor.active != SupervisorReason::None {
            // The core tells its MPC the command that went out (`ControllerCore::supervise`).
            self.shadow.command_applied(&self.out.actuation);
        }
        // The planner's answers handed over at this tick (they take effect at the next step).
        let answers = &self.rec.answers;
        while self.next_answer < answers.len() && answers[self.next_answer].0 == f.tick {
            self.core.on_path(&answers[self.next_answer].1);
            self.next_answer += 1;
        }
        Some(ShadowTick {
            tick: f.tick,
            core: self.core.mpc_output(),
            shadow: &self.sout,
            shadow_mpc: &self.shadow,
        })
    }
}
