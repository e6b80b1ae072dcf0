//! A run directory's logs, as the recorder writes them and as `run.mcap`, `plots.svg` and
//! `truck-sim replay` read them back.
//!
//! - `log/<topic>.bin`: every message of a deterministic topic, postcard, each record prefixed
//!   by its u32 little-endian length (byte-identical between two lockstep runs).
//! - `wall/<topic>.bin`: the wall-clock diagnostics (controller, planner and plant-sim timing),
//!   in the same format; kept out of `log/` because they differ from run to run.
//! - `wall/receipt_ns.bin` (realtime runs only): for every message the recorder took, in the
//!   order it took them, the topic's index in [`RECEIPT_TOPICS`] (u8) and the wall-clock time
//!   it took it (CLOCK_REALTIME, u64 little-endian nanoseconds since the Unix epoch): the log
//!   time of `run.mcap` in realtime.

use ipc_types::bus::Topic;
use serde::de::DeserializeOwned;
use std::fs::File;
use std::io::{BufReader, ErrorKind, Read};
use std::path::{Path, PathBuf};

/// The folder of the wall-clock logs inside a run directory.
pub const WALL_DIR: &str = "wall";
/// The receipt-time file inside [`WALL_DIR`].
pub const RECEIPT_FILE: &str = "receipt_ns.bin";

/// The topics whose receipt times `wall/receipt_ns.bin` records, by index.
pub const RECEIPT_TOPICS: [Topic; 9] = [
    Topic::Sensors,
    Topic::Actuation,
    Topic::PlanRequest,
    Topic::Path,
    Topic::ControllerState,
    Topic::Truth,
    Topic::ControllerTiming,
    Topic::PlannerTiming,
    Topic::PlantTiming,
];

/// Index of `topic` in [`RECEIPT_TOPICS`].
pub fn receipt_index(topic: Topic) -> u8 {
    RECEIPT_TOPICS
        .iter()
        .position(|&t| t == topic)
        .expect("a recorded topic") as u8
}

/// Where a topic's log lives: `log/` for the deterministic topics, `wall/` for the timings.
pub fn log_path(dir: &Path, topic: Topic) -> PathBuf {
    let sub = match topic {
        Topic::ControllerTiming | Topic::PlannerTiming | Topic::PlantTiming => WALL_DIR,
        _ => "log",
    };
    dir.join(sub).join(format!("{}.bin", topic.name()))
}

/// Reads a length-prefixed postcard log one message at a time.
pub struct LogReader<T> {
    r: BufReader<File>,
    buf: Vec<u8>,
    path: PathBuf,
    _msg: std::marker::PhantomData<T>,
}

impl<T: DeserializeOwned> LogReader<T> {
    /// Opens `path`; `Ok(None)` when there is no such file.
    pub fn open(path: &Path) -> Result<Option<Self>, String> {
        match File::open(path) {
            Ok(f) => Ok(Some(Self {
                r: BufReader::with_capacity(1 << 16, f),
                buf: Vec::new(),
                path: path.to_path_buf(),
                _msg: std::marker::PhantomData,
            })),
            Err(e) if e.kind() == ErrorKind::NotFound => Ok(None),
            Err(e) => Err(format!("cannot read {}: {e}", path.display())),
        }
    }

    /// The next message; `Ok(None)` at the end of the file.
    pub fn next_msg(&mut self) -> Result<Option<T>, String> {
        let mut len = [0u8; 4];
        match self.r.read_exact(&mut len) {
            Ok(()) => {}
            Err(e) if e.kind() == ErrorKind::UnexpectedEof => return Ok(None),
            Err(e) => return Err(format!("{}: {e}", self.path.display())),
        }
        self.buf.resize(u32::from_le_bytes(len) as usize, 0);
        self.r
            .read_exact(&mut self.buf)
            .map_err(|e| format!("{}: truncated record: {e}", self.path.display()))?;
        postcard::from_bytes(&self.buf).map(Some).map_err(|e| {
            // Every logged message starts with its header: a log of another layout says so.
            match postcard::take_from_bytes::<ipc_types::Header>(&self.buf) {
                Ok((h, _)) if h.version != ipc_types::PROTOCOL_VERSION => format!(
                    "{}: recorded with message protocol version {}, this build reads version {} \
                     (a run recorded before a message layout changed cannot be read: run it again)",
                    self.path.display(),
                    h.version,
                    ipc_types::PROTOCOL_VERSION
                ),
                _ => format!("{}: {e}", self.path.display()),
            }
        })
    }
}

/// Every message of `topic`'s log in `dir` (empty when the file is missing).
pub fn read_all<T: DeserializeOwned>(dir: &Path, topic: Topic) -> Result<Vec<T>, String> {
    let mut out = Vec::new();
    if let Some(mut r) = LogReader::open(&log_path(dir, topic))? {
        while let Some(m) = r.next_msg()? {
            out.push(m);
        }
    }
    Ok(out)
}

/// The receipt times of a realtime run, per topic in [`RECEIPT_TOPICS`] order; `None` when the
/// run has none (lockstep, or a run recorded before they were kept).
pub fn receipt_times(dir: &Path) -> Result<Option<Vec<Vec<u64>>>, String> {
    let path = dir.join(WALL_DIR).join(RECEIPT_FILE);
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(format!("cannot read {}: {e}", path.display())),
    };
    if bytes.len() % 9 != 0 {
        return Err(format!("{}: not whole 9-byte records", path.display()));
    }
    let mut out = vec![Vec::new(); RECEIPT_TOPICS.len()];
    for rec in bytes.chunks_exact(9) {
        let i = rec[0] as usize;
        let t = u64::from_le_bytes(rec[1..9].try_into().expect("8 bytes"));
        out.get_mut(i)
            .ok_or_else(|| format!("{}: topic index {i}", path.display()))?
            .push(t);
    }
    Ok(Some(out))
}
