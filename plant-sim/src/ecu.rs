//! The truck's ECU side of the CAN link (`--actuation can`, issue 6): takes the controller's
//! frames, keeps only valid ones, and tells the plant which command to apply.
//!
//! What a truck's ECU does with a cyclic command (J1939 practice for XBR and similar
//! messages): a frame with a wrong checksum or a bad counter (repeated, or jumped by more than
//! [`ECU_MAX_COUNTER_DELTA`]) is ignored and counted per error kind
//! (`ipc_types::can::DecodeErrorKind`); up to `ECU_MAX_COUNTER_DELTA − 1` lost frames in a row
//! are tolerated and counted ([`Ecu::lost_frames`]); the last valid complete command stays in
//! force; when no valid command has arrived for [`ECU_TIMEOUT_PERIODS`] control periods the ECU
//! reports none, and the plant brings the truck to its controlled stop.
//!
//! Timing rule: a command received at `t_rx` is in force at `t` while
//! `t - t_rx < ECU_TIMEOUT_PERIODS * period`. The plant should feed the frames of a tick with
//! [`Ecu::on_frame`] before asking [`Ecu::command`] for that tick; then dropping the frames of
//! three consecutive ticks makes the third tick's query return `None`, and two do not.

use ipc_types::can::{
    CanCommand, CanFrame, CommandDecoder, DecodeError, DecodeErrorCounts, Decoded,
};

/// Control periods without a valid command after which the ECU gives up the last one.
pub const ECU_TIMEOUT_PERIODS: u64 = 3;
/// Largest counter advance the ECU accepts: a frame after two lost ones still counts, so two
/// lost ticks do not stop the truck while three do (through [`ECU_TIMEOUT_PERIODS`]).
pub const ECU_MAX_COUNTER_DELTA: u8 = ECU_TIMEOUT_PERIODS as u8;

/// Receiver state (see the module doc).
///
/// # Memory allocation
/// None, in `new` or after.
#[derive(Debug, Clone)]
pub struct Ecu {
    period_ns: u64,
    decoder: CommandDecoder,
    latest: Option<(u64, CanCommand)>,
    frames: u64,
    timeouts: u64,
    timed_out: bool,
}

impl Ecu {
    /// An ECU expecting one command every `period_ns` (the controller's period; 0 is taken
    /// as 1 ns).
    pub fn new(period_ns: u64) -> Self {
        Self {
            period_ns: period_ns.max(1),
            decoder: CommandDecoder::with_max_counter_delta(ECU_MAX_COUNTER_DELTA),
            latest: None,
            frames: 0,
            timeouts: 0,
            timed_out: false,
        }
    }

    /// Takes one frame received at `t_ns`. Returns what the decoder made of it; rejected frames
    /// are counted in [`Ecu::errors`] and change nothing the plant sees.
    pub fn on_frame(&mut self, t_ns: u64, frame: &CanFrame) -> Result<Decoded, DecodeError> {
        self.frames += 1;
        let d = self.decoder.decode(frame)?;
        if let Some(cmd) = d.command {
            self.latest = Some((t_ns, cmd));
            self.timed_out = false;
        }
        Ok(d)
    }

    /// The command in force at `t_ns`: the latest valid complete command, or `None` (controlled
    /// stop) when there never was one or it is [`ECU_TIMEOUT_PERIODS`] periods old.
    pub fn command(&mut self, t_ns: u64) -> Option<CanCommand> {
        let (t_rx, cmd) = self.latest?;
        let timeout = ECU_TIMEOUT_PERIODS.saturating_mul(self.period_ns);
        if t_ns.saturating_sub(t_rx) >= timeout {
            if !self.timed_out {
                self.timed_out = true;
                self.timeouts += 1;
            }
            return None;
        }
        Some(cmd)
    }

    /// Rejected frames per error kind.
    pub fn errors(&self) -> &DecodeErrorCounts {
        self.decoder.errors()
    }

    /// Frames received (valid or not).
    pub fn frames_received(&self) -> u64 {
        self.frames
    }

    /// Valid complete commands received.
    pub fn commands_received(&self) -> u64 {
        self.decoder.commands()
    }

    /// Frames skipped (lost) between accepted frames.
    pub fn lost_frames(&self) -> u64 {
        self.decoder.lost_frames()
    }

    /// Times the ECU fell back to "no command" after having one.
    pub fn timeouts(&self) -> u64 {
        self.timeouts
    }

    /// Receive time of the command in force, if any.
    pub fn last_command_time_ns(&self) -> Option<u64> {
        self.latest.map(|(t, _)| t)
    }
}
