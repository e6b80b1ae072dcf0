//! The candump log format of can-utils (`candump -l`, replayed by `canplayer -I`), written into
//! any [`core::fmt::Write`] and parsed from a `&str`, without I/O or allocation.
//!
//! One line per frame: `(SECONDS.MICROS) IFACE ID#DATA`, e.g.
//! `(0000000001.020000) vcan0 0C040B2A#FF7D96FAFFFFFF05`. The identifier has 8 hex digits for a
//! 29-bit frame and 3 for an 11-bit one (that width is how the format tells them apart), data is
//! two hex digits per byte, a remote frame is `ID#R` (optionally followed by its length digit).
//! Seconds are zero-padded to 10 digits as `candump -l` writes them.
//!
//! The timestamps in this project's logs are **sim time** (seconds since the run started, from
//! the frame's tick), not wall-clock time, so a lockstep run writes the same log byte for byte
//! every time. `canplayer` replays with the recorded gaps (20 ms per tick at 50 Hz).

use super::{
    CanFrame, CAN_EFF_MASK, CAN_FLAG_EXTENDED, CAN_FLAG_REMOTE, CAN_MAX_LEN, CAN_SFF_MASK,
};
use core::fmt::Write;

/// Longest line [`write_candump_line`] writes with an interface name of up to 15 bytes (the
/// Linux `IFNAMSIZ` limit): `(` 10 `.` 6 `) ` 15 ` ` 8 `#` 16.
pub const CANDUMP_LINE_MAX: usize = 64;

/// Writes one frame as a candump log line, without the newline. `t_ns` is the (sim) time.
pub fn write_candump_line<W: Write>(
    w: &mut W,
    t_ns: u64,
    iface: &str,
    frame: &CanFrame,
) -> core::fmt::Result {
    let secs = t_ns / 1_000_000_000;
    let micros = (t_ns % 1_000_000_000) / 1_000;
    write!(w, "({secs:010}.{micros:06}) {iface} ")?;
    if frame.is_extended() {
        write!(w, "{:08X}#", frame.id & CAN_EFF_MASK)?;
    } else {
        write!(w, "{:03X}#", frame.id & CAN_SFF_MASK)?;
    }
    if frame.flags & CAN_FLAG_REMOTE != 0 {
        w.write_char('R')?;
        if frame.len > 0 {
            write!(w, "{:X}", frame.len.min(CAN_MAX_LEN as u8))?;
        }
        return Ok(());
    }
    for b in frame.payload() {
        write!(w, "{b:02X}")?;
    }
    Ok(())
}

/// A fixed buffer that holds one candump line ([`core::fmt::Write`]; overflow is an error, not
/// a panic).
#[derive(Debug, Clone, Copy)]
pub struct CandumpLine {
    buf: [u8; CANDUMP_LINE_MAX],
    len: usize,
}

impl Default for CandumpLine {
    fn default() -> Self {
        Self::new()
    }
}

impl CandumpLine {
    /// An empty line.
    pub const fn new() -> Self {
        Self {
            buf: [0; CANDUMP_LINE_MAX],
            len: 0,
        }
    }

    /// Formats `frame` into the buffer (replacing what was there).
    pub fn format(&mut self, t_ns: u64, iface: &str, frame: &CanFrame) -> core::fmt::Result {
        self.len = 0;
        write_candump_line(self, t_ns, iface, frame)
    }

    /// The text written so far.
    pub fn as_str(&self) -> &str {
        // Only whole `&str`s are ever copied in, so this never fails.
        core::str::from_utf8(&self.buf[..self.len]).unwrap_or("")
    }
}

impl Write for CandumpLine {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        let end = self.len + s.len();
        if end > CANDUMP_LINE_MAX {
            return Err(core::fmt::Error);
        }
        self.buf[self.len..end].copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}

/// One parsed log line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CandumpRecord<'a> {
    /// Timestamp [ns] (microsecond resolution).
    pub t_ns: u64,
    /// Interface name.
    pub iface: &'a str,
    /// The frame.
    pub frame: CanFrame,
}

/// Why a line is not a candump record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CandumpError {
    /// Fewer than three fields.
    MissingField,
    /// Timestamp not `(digits.6digits)`.
    BadTimestamp,
    /// No `#` in the frame field, or a bad identifier.
    BadId,
    /// Data not an even number of hex digits, or more than 8 bytes.
    BadData,
    /// CAN FD (`##`): not used by this project.
    FdNotSupported,
}

impl core::fmt::Display for CandumpError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::MissingField => "missing field",
            Self::BadTimestamp => "bad timestamp",
            Self::BadId => "bad identifier",
            Self::BadData => "bad data",
            Self::FdNotSupported => "CAN FD frame",
        })
    }
}

fn hex_digit(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    }
}

fn parse_dec(s: &str) -> Option<u64> {
    if s.is_empty() {
        return None;
    }
    let mut v: u64 = 0;
    for c in s.bytes() {
        if !c.is_ascii_digit() {
            return None;
        }
        v = v.checked_mul(10)?.checked_add((c - b'0') as u64)?;
    }
    Some(v)
}

/// Parses one candump log line (surrounding whitespace and fields after the frame are ignored).
pub fn parse_candump_line(line: &str) -> Result<CandumpRecord<'_>, CandumpError> {
    let mut fields = line.split_ascii_whitespace();
    let ts = fields.next().ok_or(CandumpError::MissingField)?;
    let iface = fields.next().ok_or(CandumpError::MissingField)?;
    let raw = fields.next().ok_or(CandumpError::MissingField)?;

    let ts = ts
        .strip_prefix('(')
        .and_then(|t| t.strip_suffix(')'))
        .ok_or(CandumpError::BadTimestamp)?;
    let (secs, micros) = ts.split_once('.').ok_or(CandumpError::BadTimestamp)?;
    if micros.len() != 6 {
        return Err(CandumpError::BadTimestamp);
    }
    let secs = parse_dec(secs).ok_or(CandumpError::BadTimestamp)?;
    let micros = parse_dec(micros).ok_or(CandumpError::BadTimestamp)?;
    let t_ns = secs
        .checked_mul(1_000_000_000)
        .and_then(|s| s.checked_add(micros * 1_000))
        .ok_or(CandumpError::BadTimestamp)?;

    let (id_str, data) = raw.split_once('#').ok_or(CandumpError::BadId)?;
    let extended = match id_str.len() {
        3 => false,
        8 => true,
        _ => return Err(CandumpError::BadId),
    };
    let mut id: u32 = 0;
    for c in id_str.bytes() {
        id = (id << 4) | hex_digit(c).ok_or(CandumpError::BadId)? as u32;
    }
    if (extended && id > CAN_EFF_MASK) || (!extended && id > CAN_SFF_MASK) {
        return Err(CandumpError::BadId);
    }
    let mut frame = CanFrame {
        id,
        flags: if extended { CAN_FLAG_EXTENDED } else { 0 },
        ..CanFrame::default()
    };
    if data.starts_with('#') {
        return Err(CandumpError::FdNotSupported);
    }
    if let Some(rest) = data.strip_prefix('R') {
        frame.flags |= CAN_FLAG_REMOTE;
        frame.len = match rest.as_bytes() {
            [] => 0,
            [c] => hex_digit(*c)
                .filter(|l| *l as usize <= CAN_MAX_LEN)
                .ok_or(CandumpError::BadData)?,
            _ => return Err(CandumpError::BadData),
        };
        return Ok(CandumpRecord { t_ns, iface, frame });
    }
    let bytes = data.as_bytes();
    if bytes.len() % 2 != 0 || bytes.len() / 2 > CAN_MAX_LEN {
        return Err(CandumpError::BadData);
    }
    for (i, pair) in bytes.chunks_exact(2).enumerate() {
        let hi = hex_digit(pair[0]).ok_or(CandumpError::BadData)?;
        let lo = hex_digit(pair[1]).ok_or(CandumpError::BadData)?;
        frame.data[i] = (hi << 4) | lo;
    }
    frame.len = (bytes.len() / 2) as u8;
    Ok(CandumpRecord { t_ns, iface, frame })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_the_candump_format() {
        let f = CanFrame::extended(0x18FE_0A2A, &[0, 0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77])
            .unwrap();
        let mut l = CandumpLine::new();
        l.format(1_700_000_000_000_001_999, "vcan0", &f).unwrap();
        assert_eq!(
            l.as_str(),
            "(1700000000.000001) vcan0 18FE0A2A#0011223344556677"
        );
        let back = parse_candump_line(l.as_str()).unwrap();
        assert_eq!(back.frame, f);
        assert_eq!(back.t_ns, 1_700_000_000_000_001_000);
        assert_eq!(back.iface, "vcan0");
    }

    #[test]
    fn standard_and_remote_frames() {
        let r = parse_candump_line("(0000000000.020000) can1 123#R4").unwrap();
        assert_eq!(r.frame.id, 0x123);
        assert!(!r.frame.is_extended());
        assert_eq!(r.frame.flags & CAN_FLAG_REMOTE, CAN_FLAG_REMOTE);
        assert_eq!(r.frame.len, 4);
        assert_eq!(r.t_ns, 20_000_000);
        let mut l = CandumpLine::new();
        l.format(r.t_ns, r.iface, &r.frame).unwrap();
        assert_eq!(l.as_str(), "(0000000000.020000) can1 123#R4");
        assert_eq!(
            parse_candump_line("(1.5) can0 123#"),
            Err(CandumpError::BadTimestamp)
        );
        assert_eq!(
            parse_candump_line("(1.000000) can0 123##1AA"),
            Err(CandumpError::FdNotSupported)
        );
        assert_eq!(
            parse_candump_line("(1.000000) can0 123#ABC"),
            Err(CandumpError::BadData)
        );
    }
}
