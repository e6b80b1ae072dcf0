//! CAN input and output of the actuation command (issue 6): SocketCAN through the `socketcan`
//! crate, the candump log `DIR/can.log`, and reading such a log back.
//!
//! The wire format (identifiers, signals, counter, checksums) is `ipc_types::can`, described
//! by `dbc/truck.dbc`. This module only moves frames: it never runs in the controller's tick.
//! Where the machine has no SocketCAN (no `/sys/class/net/IFACE`), frames travel on the
//! iceoryx2 virtual bus (`ipc_types::can::CanBusFrame`) instead and the log is still written.
//!
//! Log timestamps are sim time (see `ipc_types::can::candump`), so a lockstep run's log is
//! deterministic; the interface name written in the log is the one frames were sent on, or
//! [`DEFAULT_CAN_IFACE`] for the virtual bus, so `canplayer -I can.log` replays onto `vcan0`.

use ipc_types::can::{
    CanCommand, CanFrame, CandumpLine, CommandDecoder, CommandEncoder, DecodeError, EncodeReport,
    CAN_EFF_MASK, CAN_FLAG_ERROR, CAN_FLAG_EXTENDED, CAN_FLAG_REMOTE, CAN_MAX_LEN,
    FRAMES_PER_COMMAND,
};
use ipc_types::Actuation;
use socketcan::{
    CanAnyFrame, CanDataFrame, CanRemoteFrame, CanSocket, EmbeddedFrame, ExtendedId, Frame, Socket,
    StandardId,
};
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Interface used when `--can` names none.
pub const DEFAULT_CAN_IFACE: &str = "vcan0";

/// True when the network interface `iface` exists (`/sys/class/net/IFACE`).
pub fn interface_exists(iface: &str) -> bool {
    !iface.is_empty() && !iface.contains('/') && Path::new("/sys/class/net").join(iface).exists()
}

/// Our frame as a `socketcan` frame. `None` for an invalid identifier or length.
pub fn to_socketcan(f: &CanFrame) -> Option<socketcan::CanFrame> {
    let id: socketcan::Id = if f.is_extended() {
        ExtendedId::new(f.id)?.into()
    } else {
        StandardId::new(u16::try_from(f.id).ok()?)?.into()
    };
    if f.flags & CAN_FLAG_REMOTE != 0 {
        return CanRemoteFrame::new_remote(id, f.len as usize).map(socketcan::CanFrame::Remote);
    }
    if f.len as usize > CAN_MAX_LEN {
        return None;
    }
    CanDataFrame::new(id, f.payload()).map(socketcan::CanFrame::Data)
}

/// A `socketcan` frame as ours (FD frames longer than 8 bytes give `None`).
pub fn from_socketcan(f: &CanAnyFrame) -> Option<CanFrame> {
    let mut out = CanFrame {
        id: f.raw_id() & CAN_EFF_MASK,
        flags: if f.is_extended() {
            CAN_FLAG_EXTENDED
        } else {
            0
        },
        ..CanFrame::default()
    };
    match f {
        CanAnyFrame::Remote(r) => {
            out.flags |= CAN_FLAG_REMOTE;
            out.len = r.dlc().min(CAN_MAX_LEN) as u8;
        }
        CanAnyFrame::Error(e) => {
            out.flags |= CAN_FLAG_ERROR;
            let d = e.data();
            out.len = d.len().min(CAN_MAX_LEN) as u8;
            out.data[..out.len as usize].copy_from_slice(&d[..out.len as usize]);
        }
        CanAnyFrame::Normal(_) | CanAnyFrame::Fd(_) => {
            let d = f.data();
            if d.len() > CAN_MAX_LEN {
                return None;
            }
            out.len = d.len() as u8;
            out.data[..d.len()].copy_from_slice(d);
        }
    }
    Some(out)
}

/// A raw SocketCAN socket on one interface.
#[derive(Debug)]
pub struct SocketCanBus {
    sock: CanSocket,
    iface: String,
}

impl SocketCanBus {
    /// Opens `iface` (e.g. `vcan0`). Fails when the interface does not exist or is no CAN
    /// device; callers check [`interface_exists`] first for a friendlier message.
    pub fn open(iface: &str) -> io::Result<Self> {
        let sock = CanSocket::open(iface)?;
        Ok(Self {
            sock,
            iface: iface.to_string(),
        })
    }

    /// The interface name.
    pub fn iface(&self) -> &str {
        &self.iface
    }

    /// Sends one frame.
    pub fn send(&self, f: &CanFrame) -> io::Result<()> {
        let sf = to_socketcan(f)
            .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "invalid CAN frame"))?;
        self.sock.write_frame(&sf)
    }

    /// Waits up to `timeout` for a frame; `Ok(None)` when none came.
    pub fn recv_timeout(&self, timeout: Duration) -> io::Result<Option<CanFrame>> {
        match self.sock.read_frame_timeout(timeout) {
            Ok(f) => Ok(from_socketcan(&CanAnyFrame::from(f))),
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock
                ) =>
            {
                Ok(None)
            }
            Err(e) => Err(e),
        }
    }
}

/// Writes frames to a candump log file (`candump -l` format), buffered.
///
/// [`CanLogWriter::write_frames`] (one tick's frames) flushes to the file after writing, so a
/// crash loses at most the tick being written; [`Drop`] flushes too.
#[derive(Debug)]
pub struct CanLogWriter {
    out: BufWriter<File>,
    path: PathBuf,
    iface: String,
    line: CandumpLine,
    frames: u64,
}

impl CanLogWriter {
    /// Creates (truncates) the log at `path`; lines name `iface`.
    pub fn create(path: &Path, iface: &str) -> io::Result<Self> {
        let file = File::create(path)?;
        Ok(Self {
            out: BufWriter::with_capacity(16 * 1024, file),
            path: path.to_path_buf(),
            iface: iface.to_string(),
            line: CandumpLine::new(),
            frames: 0,
        })
    }

    /// Path of the log.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Buffers one frame at (sim) time `t_ns`.
    pub fn write_frame(&mut self, t_ns: u64, f: &CanFrame) -> io::Result<()> {
        self.line
            .format(t_ns, &self.iface, f)
            .map_err(|_| io::Error::new(io::ErrorKind::InvalidInput, "interface name too long"))?;
        self.out.write_all(self.line.as_str().as_bytes())?;
        self.out.write_all(b"\n")?;
        self.frames += 1;
        Ok(())
    }

    /// Writes the frames of one tick and flushes them to the file.
    pub fn write_frames(&mut self, t_ns: u64, frames: &[CanFrame]) -> io::Result<()> {
        for f in frames {
            self.write_frame(t_ns, f)?;
        }
        self.out.flush()
    }

    /// Flushes buffered lines to the file.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

impl Drop for CanLogWriter {
    fn drop(&mut self) {
        let _ = self.out.flush();
    }
}

/// Counts of a [`CanOutput`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CanOutputStats {
    /// Commands encoded.
    pub commands: u64,
    /// Frames produced.
    pub frames: u64,
    /// Signals clamped by the encoder.
    pub clamped: u64,
    /// Non-finite signals replaced by the encoder.
    pub non_finite: u64,
    /// Frames the socket refused (e.g. `ENOBUFS`); they are still in the log.
    pub socket_errors: u64,
}

/// The sending side in one place: encoder, optional SocketCAN interface, optional log.
/// Whoever owns it calls [`CanOutput::send`] once per actuation command and publishes the
/// returned frames on the virtual bus when there is no socket.
#[derive(Debug)]
pub struct CanOutput {
    encoder: CommandEncoder,
    socket: Option<SocketCanBus>,
    log: Option<CanLogWriter>,
    stats: CanOutputStats,
}

impl CanOutput {
    /// Opens `iface` if given (error if it cannot be opened) and creates the log if given.
    /// The log names `iface`, or [`DEFAULT_CAN_IFACE`] without one.
    pub fn new(iface: Option<&str>, log_path: Option<&Path>) -> io::Result<Self> {
        let socket = iface.map(SocketCanBus::open).transpose()?;
        let log = log_path
            .map(|p| CanLogWriter::create(p, iface.unwrap_or(DEFAULT_CAN_IFACE)))
            .transpose()?;
        Ok(Self {
            encoder: CommandEncoder::new(),
            socket,
            log,
            stats: CanOutputStats::default(),
        })
    }

    /// True when frames go to a SocketCAN interface.
    pub fn has_socket(&self) -> bool {
        self.socket.is_some()
    }

    /// Counts so far.
    pub fn stats(&self) -> CanOutputStats {
        self.stats
    }

    /// Encodes `cmd`, sends its frames on the socket (if any), logs them at `t_ns` (if a log is
    /// open) and returns them. An I/O error of the log is returned; a socket error is counted.
    pub fn send(
        &mut self,
        t_ns: u64,
        cmd: &Actuation,
    ) -> io::Result<([CanFrame; FRAMES_PER_COMMAND], EncodeReport)> {
        let mut frames = [CanFrame::default(); FRAMES_PER_COMMAND];
        let rep = self.encoder.encode(cmd, &mut frames);
        self.stats.commands += 1;
        self.stats.frames += FRAMES_PER_COMMAND as u64;
        self.stats.clamped += rep.clamped as u64;
        self.stats.non_finite += rep.non_finite as u64;
        if let Some(s) = &self.socket {
            for f in &frames {
                if s.send(f).is_err() {
                    self.stats.socket_errors += 1;
                }
            }
        }
        if let Some(l) = &mut self.log {
            l.write_frames(t_ns, &frames)?;
        }
        Ok((frames, rep))
    }
}

/// One frame read back from a log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LoggedFrame {
    /// Timestamp [ns] (microsecond resolution).
    pub t_ns: u64,
    /// Interface named in the log.
    pub iface: String,
    /// The frame.
    pub frame: CanFrame,
}

/// One command read back from a log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoggedCommand {
    /// Timestamp of the frame that completed it [ns].
    pub t_ns: u64,
    /// The command.
    pub command: CanCommand,
}

/// Why a log could not be read back.
#[derive(Debug)]
pub enum CanLogError {
    /// The file could not be read.
    Io(io::Error),
    /// The `socketcan` candump reader rejected a line (1-based).
    Parse {
        /// Line number.
        line: usize,
        /// The reader's message.
        message: String,
    },
    /// A frame that is not a classical CAN frame (line, 1-based).
    NotClassic {
        /// Line number.
        line: usize,
    },
    /// A frame the command decoder rejected (line, 1-based).
    Decode {
        /// Line number.
        line: usize,
        /// The decoder's error.
        error: DecodeError,
    },
    /// The log ends in the middle of a tick's frames.
    IncompleteTail {
        /// Frames after the last complete command.
        frames: usize,
    },
}

impl std::fmt::Display for CanLogError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io(e) => write!(f, "reading the CAN log: {e}"),
            Self::Parse { line, message } => write!(f, "CAN log line {line}: {message}"),
            Self::NotClassic { line } => {
                write!(f, "CAN log line {line}: not a classical CAN frame")
            }
            Self::Decode { line, error } => write!(f, "CAN log line {line}: {error}"),
            Self::IncompleteTail { frames } => {
                write!(
                    f,
                    "CAN log ends with {frames} frame(s) of an incomplete command"
                )
            }
        }
    }
}

impl std::error::Error for CanLogError {}

/// Reads every frame of a candump log with the `socketcan` crate's reader
/// (`socketcan::dump::Reader`), in file order.
pub fn parse_candump_file(path: &Path) -> Result<Vec<LoggedFrame>, CanLogError> {
    let reader = socketcan::dump::Reader::from_file(path).map_err(CanLogError::Io)?;
    let mut out = Vec::new();
    for (i, rec) in reader.enumerate() {
        let line = i + 1;
        let rec = rec.map_err(|e| CanLogError::Parse {
            line,
            message: e.to_string(),
        })?;
        let frame = from_socketcan(&rec.frame).ok_or(CanLogError::NotClassic { line })?;
        out.push(LoggedFrame {
            t_ns: rec.t_us * 1_000,
            iface: rec.device,
            frame,
        });
    }
    Ok(out)
}

/// Reads a candump log (socketcan's reader) and decodes it into the commands it carries, in
/// order. Strict: any frame the decoder rejects (unknown id, checksum, counter jump, ...) or an
/// incomplete last tick is an error, so "none missing, none extra" holds when this returns Ok.
pub fn parse_candump_commands(path: &Path) -> Result<Vec<LoggedCommand>, CanLogError> {
    let frames = parse_candump_file(path)?;
    let mut dec = CommandDecoder::new();
    let mut out = Vec::with_capacity(frames.len() / FRAMES_PER_COMMAND);
    let mut since = 0usize;
    for (i, lf) in frames.iter().enumerate() {
        let d = dec
            .decode(&lf.frame)
            .map_err(|error| CanLogError::Decode { line: i + 1, error })?;
        since += 1;
        if let Some(command) = d.command {
            out.push(LoggedCommand {
                t_ns: lf.t_ns,
                command,
            });
            since = 0;
        }
    }
    if since != 0 {
        return Err(CanLogError::IncompleteTail { frames: since });
    }
    Ok(out)
}
