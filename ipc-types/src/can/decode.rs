//! The decoder: frames one at a time → checked signals and complete [`CanCommand`]s, with the
//! errors counted per kind (see the module doc of [`super`] for the checks and the counter
//! rules). Its items are re-exported from [`super`].

use super::{
    brake_from_xbr, command_crc, mode_from_code, xbr_checksum, CanCommand, CanFrame,
    CommandMessage, J1939Id, SignalSpec, BRAKE_CONTROLLER_SA, CAN_EFF_MASK, CAN_FLAG_ERROR,
    CAN_FLAG_REMOTE, CAN_MAX_LEN, CONTROLLER_SA, FRAMES_PER_COMMAND, GLOBAL_ADDRESS, PGN_CURVATURE,
    PGN_VREF, PGN_XBR, RAW16_VALID_MAX, SIG_CURVATURE, SIG_CURV_COUNTER, SIG_CURV_CRC, SIG_VREF,
    SIG_VREF_COUNTER, SIG_VREF_CRC, SIG_VREF_MODE, SIG_XBR_ACCEL_DEMAND, SIG_XBR_CHECKSUM,
    SIG_XBR_CONTROL_MODE, SIG_XBR_COUNTER, XBR_MODE_MAXIMUM,
};
use crate::ActuationMode;

/// The kind of a [`DecodeError`], for counting (index with `as usize`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum DecodeErrorKind {
    /// See [`DecodeError::ErrorFrame`].
    ErrorFrame = 0,
    /// See [`DecodeError::RemoteFrame`].
    RemoteFrame = 1,
    /// See [`DecodeError::NotExtended`].
    NotExtended = 2,
    /// See [`DecodeError::InvalidId`].
    InvalidId = 3,
    /// See [`DecodeError::UnknownId`].
    UnknownId = 4,
    /// See [`DecodeError::WrongSource`].
    WrongSource = 5,
    /// See [`DecodeError::WrongDestination`].
    WrongDestination = 6,
    /// See [`DecodeError::BadLength`].
    BadLength = 7,
    /// See [`DecodeError::BadChecksum`].
    BadChecksum = 8,
    /// See [`DecodeError::RepeatedCounter`].
    RepeatedCounter = 9,
    /// See [`DecodeError::CounterJump`].
    CounterJump = 10,
    /// See [`DecodeError::InvalidSignal`].
    InvalidSignal = 11,
}

impl DecodeErrorKind {
    /// Number of kinds.
    pub const COUNT: usize = 12;
    /// Every kind, in index order.
    pub const ALL: [DecodeErrorKind; Self::COUNT] = [
        Self::ErrorFrame,
        Self::RemoteFrame,
        Self::NotExtended,
        Self::InvalidId,
        Self::UnknownId,
        Self::WrongSource,
        Self::WrongDestination,
        Self::BadLength,
        Self::BadChecksum,
        Self::RepeatedCounter,
        Self::CounterJump,
        Self::InvalidSignal,
    ];
}

/// Why a frame was not accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecodeError {
    /// An error frame.
    ErrorFrame,
    /// A remote-transmission request.
    RemoteFrame,
    /// An 11-bit identifier (J1939 uses 29-bit identifiers only).
    NotExtended,
    /// Identifier has bits above bit 28.
    InvalidId {
        /// The identifier.
        id: u32,
    },
    /// Not one of the three command PGNs.
    UnknownId {
        /// The identifier.
        id: u32,
    },
    /// A command PGN from another source address than [`CONTROLLER_SA`].
    WrongSource {
        /// Source address found.
        source: u8,
    },
    /// XBR addressed to another node than [`BRAKE_CONTROLLER_SA`] (or global).
    WrongDestination {
        /// Destination address found.
        destination: u8,
    },
    /// Data length is not 8.
    BadLength {
        /// Which message.
        message: CommandMessage,
        /// Length found.
        len: u8,
    },
    /// Checksum or CRC does not match.
    BadChecksum {
        /// Which message.
        message: CommandMessage,
        /// Value computed over the frame.
        expected: u8,
        /// Value in the frame.
        found: u8,
    },
    /// Same counter as this message's previous accepted frame.
    RepeatedCounter {
        /// Which message.
        message: CommandMessage,
        /// The counter.
        counter: u8,
    },
    /// Counter advanced by more than the decoder allows; the receiver re-synchronises on
    /// `found`.
    CounterJump {
        /// Which message.
        message: CommandMessage,
        /// Counter that was due.
        expected: u8,
        /// Counter found.
        found: u8,
    },
    /// A signal holds "error / not available" or an undefined enumeration value.
    InvalidSignal {
        /// Which message.
        message: CommandMessage,
        /// The signal's DBC name.
        signal: &'static str,
        /// Its raw value.
        raw: u16,
    },
}

impl DecodeError {
    /// The kind, for counting.
    pub const fn kind(&self) -> DecodeErrorKind {
        match self {
            Self::ErrorFrame => DecodeErrorKind::ErrorFrame,
            Self::RemoteFrame => DecodeErrorKind::RemoteFrame,
            Self::NotExtended => DecodeErrorKind::NotExtended,
            Self::InvalidId { .. } => DecodeErrorKind::InvalidId,
            Self::UnknownId { .. } => DecodeErrorKind::UnknownId,
            Self::WrongSource { .. } => DecodeErrorKind::WrongSource,
            Self::WrongDestination { .. } => DecodeErrorKind::WrongDestination,
            Self::BadLength { .. } => DecodeErrorKind::BadLength,
            Self::BadChecksum { .. } => DecodeErrorKind::BadChecksum,
            Self::RepeatedCounter { .. } => DecodeErrorKind::RepeatedCounter,
            Self::CounterJump { .. } => DecodeErrorKind::CounterJump,
            Self::InvalidSignal { .. } => DecodeErrorKind::InvalidSignal,
        }
    }
}

impl core::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::ErrorFrame => f.write_str("error frame"),
            Self::RemoteFrame => f.write_str("remote frame"),
            Self::NotExtended => f.write_str("11-bit identifier"),
            Self::InvalidId { id } => write!(f, "identifier {id:#X} wider than 29 bits"),
            Self::UnknownId { id } => write!(f, "unknown identifier {id:08X}"),
            Self::WrongSource { source } => write!(f, "command from source address {source:#04X}"),
            Self::WrongDestination { destination } => {
                write!(f, "XBR to destination {destination:#04X}")
            }
            Self::BadLength { message, len } => write!(f, "{message:?}: length {len}, want 8"),
            Self::BadChecksum {
                message,
                expected,
                found,
            } => write!(
                f,
                "{message:?}: checksum {found:#X}, computed {expected:#X}"
            ),
            Self::RepeatedCounter { message, counter } => {
                write!(f, "{message:?}: counter {counter} repeated")
            }
            Self::CounterJump {
                message,
                expected,
                found,
            } => write!(f, "{message:?}: counter {found}, expected {expected}"),
            Self::InvalidSignal {
                message,
                signal,
                raw,
            } => write!(f, "{message:?}: {signal} raw {raw:#X} invalid"),
        }
    }
}

/// Errors counted per [`DecodeErrorKind`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecodeErrorCounts {
    counts: [u64; DecodeErrorKind::COUNT],
}

impl DecodeErrorCounts {
    /// Counts one error.
    pub fn record(&mut self, e: &DecodeError) {
        let c = &mut self.counts[e.kind() as usize];
        *c = c.saturating_add(1);
    }
    /// Errors of `kind` so far.
    pub const fn get(&self, kind: DecodeErrorKind) -> u64 {
        self.counts[kind as usize]
    }
    /// All errors so far.
    pub fn total(&self) -> u64 {
        self.counts.iter().fold(0u64, |a, c| a.saturating_add(*c))
    }
}

/// The signal content of one accepted frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CommandSignal {
    /// From XBR.
    Brake {
        /// Brake demand b_d [m/s²] (0 when the control mode is "override disabled").
        brake_demand_mps2: f64,
        /// XBR Control Mode (0..=2).
        control_mode: u8,
    },
    /// From VREF_CMD.
    VRef {
        /// Reference speed [m/s].
        vref_mps: f64,
        /// Actuation mode.
        mode: ActuationMode,
    },
    /// From CURV_CMD.
    Curvature {
        /// Curvature demand [1/m].
        curvature_demand_1pm: f64,
    },
}

/// An accepted frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decoded {
    /// Which message it was.
    pub message: CommandMessage,
    /// Its counter.
    pub counter: u8,
    /// Frames of this message skipped before it (counter advance − 1; 0 in sequence).
    pub lost: u8,
    /// Its content.
    pub signal: CommandSignal,
    /// The complete command, when this frame completed the set of its tick.
    pub command: Option<CanCommand>,
}

/// Takes frames one at a time, checks them, and assembles commands (see the module doc).
///
/// # Memory allocation
/// None.
#[derive(Debug, Clone)]
pub struct CommandDecoder {
    last_counter: [Option<u8>; FRAMES_PER_COMMAND],
    pending: [Option<(u8, CommandSignal)>; FRAMES_PER_COMMAND],
    errors: DecodeErrorCounts,
    commands: u64,
    lost: u64,
    max_delta: u8,
}

impl Default for CommandDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl CommandDecoder {
    /// A strict decoder: each message's counter must advance by exactly 1 (any counter is
    /// accepted for a message's first frame).
    pub const fn new() -> Self {
        Self::with_max_counter_delta(1)
    }

    /// A decoder that accepts a counter advance of 1..=`max_delta` (clamped to 1..=15), counting
    /// the skipped frames as lost.
    pub const fn with_max_counter_delta(max_delta: u8) -> Self {
        Self {
            last_counter: [None; FRAMES_PER_COMMAND],
            pending: [None; FRAMES_PER_COMMAND],
            errors: DecodeErrorCounts {
                counts: [0; DecodeErrorKind::COUNT],
            },
            commands: 0,
            lost: 0,
            max_delta: if max_delta < 1 {
                1
            } else if max_delta > 15 {
                15
            } else {
                max_delta
            },
        }
    }

    /// Frames skipped by accepted counter advances greater than 1, over all three messages.
    pub const fn lost_frames(&self) -> u64 {
        self.lost
    }

    /// Errors so far, per kind.
    pub const fn errors(&self) -> &DecodeErrorCounts {
        &self.errors
    }

    /// Complete commands assembled so far.
    pub const fn commands(&self) -> u64 {
        self.commands
    }

    /// Checks one frame; on success returns its content and, when it completed its tick's set,
    /// the full command. Errors are counted in [`CommandDecoder::errors`].
    pub fn decode(&mut self, frame: &CanFrame) -> Result<Decoded, DecodeError> {
        let r = self.decode_inner(frame);
        if let Err(e) = &r {
            self.errors.record(e);
        }
        r
    }

    fn decode_inner(&mut self, frame: &CanFrame) -> Result<Decoded, DecodeError> {
        if frame.flags & CAN_FLAG_ERROR != 0 {
            return Err(DecodeError::ErrorFrame);
        }
        if frame.flags & CAN_FLAG_REMOTE != 0 {
            return Err(DecodeError::RemoteFrame);
        }
        if !frame.is_extended() {
            return Err(DecodeError::NotExtended);
        }
        if frame.id > CAN_EFF_MASK {
            return Err(DecodeError::InvalidId { id: frame.id });
        }
        let j = J1939Id::from_raw(frame.id);
        let message = match j.pgn {
            PGN_XBR => CommandMessage::Xbr,
            PGN_VREF => CommandMessage::VRef,
            PGN_CURVATURE => CommandMessage::Curvature,
            _ => return Err(DecodeError::UnknownId { id: frame.id }),
        };
        if j.source != CONTROLLER_SA {
            return Err(DecodeError::WrongSource { source: j.source });
        }
        if message == CommandMessage::Xbr
            && j.destination != BRAKE_CONTROLLER_SA
            && j.destination != GLOBAL_ADDRESS
        {
            return Err(DecodeError::WrongDestination {
                destination: j.destination,
            });
        }
        if frame.len as usize != CAN_MAX_LEN {
            return Err(DecodeError::BadLength {
                message,
                len: frame.len,
            });
        }
        let d = &frame.data;
        let (counter, expected, found) = match message {
            CommandMessage::Xbr => {
                let c = SIG_XBR_COUNTER.get(d) as u8;
                (
                    c,
                    xbr_checksum(frame.id, d, c),
                    SIG_XBR_CHECKSUM.get(d) as u8,
                )
            }
            CommandMessage::VRef => (
                SIG_VREF_COUNTER.get(d) as u8,
                command_crc(frame.id, d),
                SIG_VREF_CRC.get(d) as u8,
            ),
            CommandMessage::Curvature => (
                SIG_CURV_COUNTER.get(d) as u8,
                command_crc(frame.id, d),
                SIG_CURV_CRC.get(d) as u8,
            ),
        };
        if expected != found {
            return Err(DecodeError::BadChecksum {
                message,
                expected,
                found,
            });
        }
        let i = message.index();
        let mut lost = 0u8;
        if let Some(last) = self.last_counter[i] {
            let delta = counter.wrapping_sub(last) & 0x0F;
            if delta == 0 {
                return Err(DecodeError::RepeatedCounter { message, counter });
            }
            if delta > self.max_delta {
                self.last_counter[i] = Some(counter);
                self.pending[i] = None;
                return Err(DecodeError::CounterJump {
                    message,
                    expected: (last + 1) & 0x0F,
                    found: counter,
                });
            }
            lost = delta - 1;
        }
        self.last_counter[i] = Some(counter);
        self.lost += lost as u64;
        let signal = match decode_signal(message, d) {
            Ok(s) => s,
            Err(e) => {
                self.pending[i] = None;
                return Err(e);
            }
        };
        self.pending[i] = Some((counter, signal));
        let command = self.complete(counter);
        Ok(Decoded {
            message,
            counter,
            lost,
            signal,
            command,
        })
    }

    fn complete(&mut self, counter: u8) -> Option<CanCommand> {
        let mut cmd = CanCommand {
            counter,
            ..CanCommand::default()
        };
        for p in &self.pending {
            match p {
                Some((c, s)) if *c == counter => match *s {
                    CommandSignal::Brake {
                        brake_demand_mps2, ..
                    } => cmd.brake_demand_mps2 = brake_demand_mps2,
                    CommandSignal::VRef { vref_mps, mode } => {
                        cmd.vref_mps = vref_mps;
                        cmd.mode = mode;
                    }
                    CommandSignal::Curvature {
                        curvature_demand_1pm,
                    } => cmd.curvature_demand_1pm = curvature_demand_1pm,
                },
                _ => return None,
            }
        }
        self.pending = [None; FRAMES_PER_COMMAND];
        self.commands += 1;
        Some(cmd)
    }
}

fn decode_signal(message: CommandMessage, d: &[u8; 8]) -> Result<CommandSignal, DecodeError> {
    let invalid = |signal: &SignalSpec, raw: u64| DecodeError::InvalidSignal {
        message,
        signal: signal.name,
        raw: raw as u16,
    };
    match message {
        CommandMessage::Xbr => {
            let raw = SIG_XBR_ACCEL_DEMAND.get(d);
            if raw > RAW16_VALID_MAX {
                return Err(invalid(&SIG_XBR_ACCEL_DEMAND, raw));
            }
            let mode = SIG_XBR_CONTROL_MODE.get(d) as u8;
            if mode > XBR_MODE_MAXIMUM {
                return Err(invalid(&SIG_XBR_CONTROL_MODE, mode as u64));
            }
            Ok(CommandSignal::Brake {
                brake_demand_mps2: brake_from_xbr(raw, mode),
                control_mode: mode,
            })
        }
        CommandMessage::VRef => {
            let raw = SIG_VREF.get(d);
            if raw > RAW16_VALID_MAX {
                return Err(invalid(&SIG_VREF, raw));
            }
            let code = SIG_VREF_MODE.get(d);
            let mode = mode_from_code(code as u8).ok_or(invalid(&SIG_VREF_MODE, code))?;
            Ok(CommandSignal::VRef {
                vref_mps: SIG_VREF.to_physical(raw),
                mode,
            })
        }
        CommandMessage::Curvature => {
            let raw = SIG_CURVATURE.get(d);
            if raw > RAW16_VALID_MAX {
                return Err(invalid(&SIG_CURVATURE, raw));
            }
            Ok(CommandSignal::Curvature {
                curvature_demand_1pm: SIG_CURVATURE.to_physical(raw),
            })
        }
    }
}
