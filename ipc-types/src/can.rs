//! CAN wire codec for the actuation command: J1939 identifiers, the three command frames, and the
//! raw-frame message of the virtual bus (DESIGN.md, "CAN encoder"; issue 6).
//!
//! Pure data transformation: no I/O, no allocation, no panics on any input (the hot-path rules
//! of STYLE.md). Sockets and log files live in `plant-sim::can_io`. The bit layout of every
//! signal is written down once more in `dbc/truck.dbc`, and a test checks that the two agree
//! signal by signal ([`MESSAGES`] is what it compares).
//!
//! # Bus and addresses (SAE J1939-21)
//! 29-bit identifier = priority (3 bits) | EDP | DP | PDU format PF (8) | PDU specific PS (8) |
//! source address SA (8). PF < 240 is PDU1 (PS is the destination address), PF ≥ 240 is PDU2
//! (PS is the group extension, the frame is broadcast).
//! - The controller transmits from [`CONTROLLER_SA`] = 0x2A (42, the J1939 preferred address of
//!   the headway / adaptive cruise controller, the usual sender of XBR).
//! - The brake demand goes to the brake system controller [`BRAKE_CONTROLLER_SA`] = 0x0B.
//! - All three messages use priority [`COMMAND_PRIORITY`] = 3 (the J1939 default of XBR; the two
//!   proprietary messages carry control commands of the same criticality, so they get the same
//!   priority instead of the proprietary-B default 6).
//!
//! # Messages (every control tick, 50 Hz with the default controller rate)
//! One [`Actuation`](crate::Actuation) becomes [`FRAMES_PER_COMMAND`] = 3 frames, sent back to
//! back every tick (rate divisor 1):
//!
//! | message | PGN | id | content |
//! | --- | --- | --- | --- |
//! | XBR (External Brake Request, J1939-71) | 0x0400 (1024), PDU1 → 0x0B | `0C040B2A` | brake demand as External Acceleration Demand |
//! | VREF_CMD (proprietary B) | 0xFF10 | `0CFF102A` | reference speed vRef, actuation mode |
//! | CURV_CMD (proprietary B) | 0xFF11 | `0CFF112A` | curvature demand |
//!
//! Byte order is Intel (little endian) throughout, as J1939 prescribes; unused bits are sent as
//! 1 (J1939 "not available"). Bit numbers below count from bit 0 = least significant bit of
//! byte 0 (the DBC convention; J1939-71 writes the same place as "byte 1, bit 1").
//!
//! **XBR, 8 bytes** (J1939-71 layout):
//! - bits 0–15 External Acceleration Demand (SPN 2920): 1/2048 m/s² per bit, offset −15.687 m/s²,
//!   valid raw 0..=0xFAFF (−15.687…+15.687 m/s²). Brake demand b_d ≥ 0 is a deceleration, so the
//!   demand is −b_d. Resolution 0.000488 m/s²; brake range 0…15.687 m/s² (config: 0…6).
//! - bits 16–17 XBR EBI Mode (SPN 2914) = 2 "endurance brake integration allowed" (the brake
//!   controller may blend in the retarder).
//! - bits 18–19 XBR Priority (SPN 2915) = 1 "high priority" (0 "highest" is left to an
//!   emergency system such as AEBS).
//! - bits 20–21 XBR Control Mode (SPN 2916) = 2 "acceleration control, maximum mode" while
//!   b_d > 0, 0 "override disabled" when b_d = 0 (no brake request; the demand field then
//!   carries 0 m/s²). The decoder reads 0 as b_d = 0 and rejects 3 ("not defined").
//! - bits 24–31 XBR Urgency (SPN 4099): 0.4 %/bit; 100 % with maximum mode, 0 % with override
//!   disabled.
//! - bits 56–59 XBR Message Counter (SPN 3189), bits 60–63 XBR Message Checksum (SPN 3188):
//!   `sum = data[0] + … + data[6] + (counter & 0x0F) + id[0] + id[1] + id[2] + id[3]` (the four
//!   bytes of the 29-bit identifier), `checksum = ((sum >> 4) + sum) & 0x0F` ([`xbr_checksum`];
//!   the SPN 3188 definition of J1939-71 as it is commonly implemented, the same formula TSC1
//!   uses for SPN 4206; the standard's own text was not at hand to re-check it).
//!
//! **VREF_CMD, 8 bytes**:
//! - bits 0–15 vRef: 1/512 m/s per bit, offset −64 m/s, valid raw 0..=0xFAFF (−64…61.498 m/s);
//!   resolution 0.00195 m/s. Zero is raw 0x8000 exactly. Config range −2.78…22.22 m/s (and the
//!   validation limits −20…50 m/s) fit.
//! - bits 16–19 actuation mode ([`ActuationMode`] 0–5; 15 "not available"; others rejected).
//! - bits 48–51 message counter, bits 56–63 CRC-8 ([`crc8_j1850`] over the four identifier
//!   bytes, least significant first, then data bytes 0–6).
//!
//! **CURV_CMD, 8 bytes**:
//! - bits 0–15 curvature demand c_d: 1/16384 1/m per bit, offset −2 1/m, valid raw 0..=0xFAFF
//!   (−2…1.9218 1/m); resolution 0.000061 1/m, left positive. Config ±0.17 1/m (validation
//!   limit ±1) fits with headroom.
//! - bits 48–51 message counter, bits 56–63 CRC-8 as in VREF_CMD.
//!
//! # Counter and completeness
//! The encoder keeps one 4-bit counter for the command and writes it into all three frames of a
//! tick, then increments it (mod 16). The decoder checks each message's counter against that
//! message's previous accepted one, in the manner of AUTOSAR E2E profile 1: the same value is a
//! repeat (rejected: a frozen sender); an advance by 1 is in sequence; an advance by 2 up to the
//! decoder's `max_counter_delta` is accepted with the skipped frames counted as lost; a larger
//! advance is a jump: the frame is rejected and the receiver re-synchronises on it, so the next
//! frame in sequence is accepted again. [`CommandDecoder::new`] is strict (`max_counter_delta` 1,
//! for checking logs: any loss is an error); a receiver such as the ECU allows a few lost frames
//! with [`CommandDecoder::with_max_counter_delta`]. A full [`CanCommand`] is emitted when all
//! three messages with the same counter value have been accepted.
//!
//! # Out-of-range and non-finite input
//! Values outside a signal's range are clamped to it and counted in [`EncodeReport::clamped`];
//! the raw value never wraps. A brake demand below 0 is clamped to 0. A NaN or infinite value is
//! replaced by a defined safe value and counted in [`EncodeReport::non_finite`]: vRef → 0 m/s,
//! brake demand → [`NON_FINITE_BRAKE_DEMAND_MPS2`], curvature → 0 (straight ahead).
//!
//! # Files
//! This file holds the wire: frames, J1939 identifiers, checksums, bit layout, signals and
//! messages. The encoder ([`CommandEncoder`], `can/encode.rs`) and the decoder
//! ([`CommandDecoder`], `can/decode.rs`) are private submodules re-exported here, so their
//! paths are `ipc_types::can::*`; the candump log format is [`candump`].

pub mod candump;
mod decode;
mod encode;

use crate::{ActuationMode, Header};
use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use serde::{Deserialize, Serialize};

pub use candump::{
    parse_candump_line, write_candump_line, CandumpError, CandumpLine, CandumpRecord,
    CANDUMP_LINE_MAX,
};
pub use decode::{
    CommandDecoder, CommandSignal, DecodeError, DecodeErrorCounts, DecodeErrorKind, Decoded,
};
pub use encode::{quantised_command, CommandEncoder, EncodeReport, EncoderTotals};

/// [`CanFrame::flags`]: the identifier is a 29-bit extended identifier.
pub const CAN_FLAG_EXTENDED: u8 = 0x01;
/// [`CanFrame::flags`]: remote transmission request.
pub const CAN_FLAG_REMOTE: u8 = 0x02;
/// [`CanFrame::flags`]: error frame (from the controller, not a data frame).
pub const CAN_FLAG_ERROR: u8 = 0x04;
/// Largest 29-bit identifier.
pub const CAN_EFF_MASK: u32 = 0x1FFF_FFFF;
/// Largest 11-bit identifier.
pub const CAN_SFF_MASK: u32 = 0x7FF;
/// Data bytes of a classical CAN frame.
pub const CAN_MAX_LEN: usize = 8;

/// Source address of the controller (J1939 preferred address 42, headway controller).
pub const CONTROLLER_SA: u8 = 0x2A;
/// Address of the brake system controller, destination of XBR.
pub const BRAKE_CONTROLLER_SA: u8 = 0x0B;
/// J1939 global (broadcast) destination address.
pub const GLOBAL_ADDRESS: u8 = 0xFF;
/// Priority of the three command messages.
pub const COMMAND_PRIORITY: u8 = 3;
/// PGN of the External Brake Request (XBR), PDU1.
pub const PGN_XBR: u32 = 0x0400;
/// Proprietary-B PGN of the reference-speed command.
pub const PGN_VREF: u32 = 0xFF10;
/// Proprietary-B PGN of the curvature command.
pub const PGN_CURVATURE: u32 = 0xFF11;
/// 29-bit identifier of XBR from the controller to the brake controller: `0x0C040B2A`.
pub const XBR_ID: u32 = J1939Id::pdu1(
    COMMAND_PRIORITY,
    PGN_XBR,
    BRAKE_CONTROLLER_SA,
    CONTROLLER_SA,
)
.raw();
/// 29-bit identifier of VREF_CMD: `0x0CFF102A`.
pub const VREF_ID: u32 = J1939Id::pdu2(COMMAND_PRIORITY, PGN_VREF, CONTROLLER_SA).raw();
/// 29-bit identifier of CURV_CMD: `0x0CFF112A`.
pub const CURVATURE_ID: u32 = J1939Id::pdu2(COMMAND_PRIORITY, PGN_CURVATURE, CONTROLLER_SA).raw();
/// Frames per command (one tick).
pub const FRAMES_PER_COMMAND: usize = 3;
/// The command is sent every control tick (rate divisor 1): 50 Hz at the default rate.
pub const COMMAND_RATE_DIVISOR: u32 = 1;
/// Brake demand sent when the controller's brake demand is NaN or infinite [m/s²]: a firm stop
/// that stays inside the default brake limit of 6 m/s².
pub const NON_FINITE_BRAKE_DEMAND_MPS2: f64 = 3.0;
/// Largest raw value of a valid 16-bit J1939 parameter (0xFB00..=0xFFFF mean error / not
/// available).
pub const RAW16_VALID_MAX: u64 = 0xFAFF;
/// Largest brake demand the XBR demand can carry [m/s²] (−offset of SPN 2920).
pub const BRAKE_DEMAND_MAX_MPS2: f64 = 15.687;

/// XBR control mode (SPN 2916): override disabled.
pub const XBR_MODE_OVERRIDE_DISABLED: u8 = 0;
/// XBR control mode (SPN 2916): acceleration control with addition mode.
pub const XBR_MODE_ADDITION: u8 = 1;
/// XBR control mode (SPN 2916): acceleration control with maximum mode.
pub const XBR_MODE_MAXIMUM: u8 = 2;
/// XBR EBI mode (SPN 2914) sent: endurance brake integration allowed.
pub const XBR_EBI_ALLOWED: u8 = 2;
/// XBR priority (SPN 2915) sent: high priority.
pub const XBR_PRIORITY_HIGH: u8 = 1;
/// XBR urgency raw value for 100 % (0.4 %/bit).
pub const XBR_URGENCY_FULL: u8 = 250;

/// One classical CAN frame, laid out like Linux `struct can_frame` (16 bytes) but with the
/// frame-format bits in [`CanFrame::flags`] instead of the top bits of the identifier.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize, ZeroCopySend,
)]
#[repr(C)]
pub struct CanFrame {
    /// Identifier: 29 bits when [`CAN_FLAG_EXTENDED`] is set, 11 bits otherwise.
    pub id: u32,
    /// Number of valid data bytes (0..=8; larger values are malformed).
    pub len: u8,
    /// [`CAN_FLAG_EXTENDED`], [`CAN_FLAG_REMOTE`], [`CAN_FLAG_ERROR`].
    pub flags: u8,
    /// Zero; keeps `data` aligned as in `struct can_frame`.
    pub reserved: [u8; 2],
    /// Payload; bytes past `len` are zero when built by [`CanFrame::extended`].
    pub data: [u8; CAN_MAX_LEN],
}

impl CanFrame {
    /// An extended (29-bit) data frame. `None` when `id` has more than 29 bits or `data` more
    /// than 8 bytes.
    pub fn extended(id: u32, data: &[u8]) -> Option<Self> {
        Self::build(id, data, CAN_FLAG_EXTENDED, CAN_EFF_MASK)
    }

    /// A standard (11-bit) data frame. `None` when `id` has more than 11 bits or `data` more
    /// than 8 bytes.
    pub fn standard(id: u32, data: &[u8]) -> Option<Self> {
        Self::build(id, data, 0, CAN_SFF_MASK)
    }

    fn build(id: u32, data: &[u8], flags: u8, mask: u32) -> Option<Self> {
        if id > mask || data.len() > CAN_MAX_LEN {
            return None;
        }
        let mut f = Self {
            id,
            len: data.len() as u8,
            flags,
            ..Self::default()
        };
        f.data[..data.len()].copy_from_slice(data);
        Some(f)
    }

    /// True for a 29-bit identifier.
    pub const fn is_extended(&self) -> bool {
        self.flags & CAN_FLAG_EXTENDED != 0
    }

    /// The valid data bytes (at most 8, whatever `len` says).
    pub fn payload(&self) -> &[u8] {
        &self.data[..(self.len as usize).min(CAN_MAX_LEN)]
    }
}

/// One frame on the virtual CAN bus: the iceoryx2 message that carries raw frames where
/// SocketCAN is absent (DESIGN.md). Publish-subscribe, one sample per frame, in send order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ZeroCopySend)]
#[repr(C)]
pub struct CanBusFrame {
    /// `seq` counts frames of this publisher; `sim_time_ns` is the tick the frame belongs to.
    pub header: Header,
    /// Time the frame was put on the bus [ns of sim time] (the candump log's timestamp).
    pub t_ns: u64,
    /// The frame.
    pub frame: CanFrame,
}

/// A J1939 29-bit identifier, taken apart (J1939-21).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct J1939Id {
    /// Priority 0 (highest) ..= 7.
    pub priority: u8,
    /// Parameter group number (18 bits: EDP, DP, PF, and PS for PDU2; PS is 0 for PDU1).
    pub pgn: u32,
    /// Destination address (PDU1); [`GLOBAL_ADDRESS`] for PDU2.
    pub destination: u8,
    /// Source address.
    pub source: u8,
}

impl J1939Id {
    /// A PDU1 (destination-specific) identifier. `pgn`'s PS byte is ignored.
    pub const fn pdu1(priority: u8, pgn: u32, destination: u8, source: u8) -> Self {
        Self {
            priority: priority & 7,
            pgn: pgn & 0x3_FF00,
            destination,
            source,
        }
    }

    /// A PDU2 (broadcast) identifier.
    pub const fn pdu2(priority: u8, pgn: u32, source: u8) -> Self {
        Self {
            priority: priority & 7,
            pgn: pgn & 0x3_FFFF,
            destination: GLOBAL_ADDRESS,
            source,
        }
    }

    /// True when PF < 240 (PDU1: PS is a destination address).
    pub const fn is_pdu1(&self) -> bool {
        ((self.pgn >> 8) & 0xFF) < 240
    }

    /// The 29-bit identifier.
    pub const fn raw(&self) -> u32 {
        let ps = if self.is_pdu1() {
            self.destination as u32
        } else {
            self.pgn & 0xFF
        };
        ((self.priority as u32 & 7) << 26)
            | ((self.pgn & 0x3_FF00) << 8)
            | (ps << 8)
            | self.source as u32
    }

    /// Takes a 29-bit identifier apart (bits above 28 are ignored).
    pub const fn from_raw(raw: u32) -> Self {
        let raw = raw & CAN_EFF_MASK;
        let priority = ((raw >> 26) & 7) as u8;
        let pf = (raw >> 16) & 0xFF;
        let ps = (raw >> 8) & 0xFF;
        let dp_edp = (raw >> 24) & 3;
        let source = (raw & 0xFF) as u8;
        if pf < 240 {
            Self {
                priority,
                pgn: (dp_edp << 16) | (pf << 8),
                destination: ps as u8,
                source,
            }
        } else {
            Self {
                priority,
                pgn: (dp_edp << 16) | (pf << 8) | ps,
                destination: GLOBAL_ADDRESS,
                source,
            }
        }
    }
}

/// XBR Message Checksum (SPN 3188, J1939-71): the 7 data bytes, the counter and the 4 bytes of
/// the identifier summed, then folded to 4 bits: `((sum >> 4) + sum) & 0x0F`.
pub fn xbr_checksum(id: u32, data: &[u8; 8], counter: u8) -> u8 {
    let mut sum: u32 = 0;
    for b in &data[..7] {
        sum += *b as u32;
    }
    sum += (counter & 0x0F) as u32;
    for b in id.to_le_bytes() {
        sum += b as u32;
    }
    (((sum >> 4) + sum) & 0x0F) as u8
}

/// CRC-8 SAE J1850: polynomial 0x1D, initial value 0xFF, final XOR 0xFF, no reflection (check
/// value of "123456789" is 0x4B). Used by the proprietary messages over the identifier's four
/// bytes (least significant first) and data bytes 0–6.
pub fn crc8_j1850(bytes: &[u8]) -> u8 {
    crc8_j1850_update(0xFF, bytes) ^ 0xFF
}

fn crc8_j1850_update(mut crc: u8, bytes: &[u8]) -> u8 {
    for b in bytes {
        crc ^= *b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ 0x1D
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// The CRC of a proprietary command frame (see [`crc8_j1850`]).
pub fn command_crc(id: u32, data: &[u8; 8]) -> u8 {
    let crc = crc8_j1850_update(0xFF, &id.to_le_bytes());
    crc8_j1850_update(crc, &data[..7]) ^ 0xFF
}

/// Layout and scaling of one signal, in DBC terms (Intel byte order, unsigned raw value):
/// `physical = raw * factor + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalSpec {
    /// Name in `dbc/truck.dbc`.
    pub name: &'static str,
    /// Start bit (least significant bit of the signal; bit 0 = LSB of byte 0).
    pub start_bit: u8,
    /// Length in bits.
    pub length: u8,
    /// Scale per raw bit.
    pub factor: f64,
    /// Physical value of raw 0.
    pub offset: f64,
    /// Smallest physical value.
    pub min: f64,
    /// Largest physical value.
    pub max: f64,
    /// Unit as written in the DBC.
    pub unit: &'static str,
}

impl SignalSpec {
    /// Largest raw value the field can hold.
    pub const fn raw_field_max(&self) -> u64 {
        if self.length >= 64 {
            u64::MAX
        } else {
            (1u64 << self.length) - 1
        }
    }

    /// Physical value to raw: clamps to `[min, max]` (the bool says whether it had to), then
    /// rounds to the nearest step. `x` must be finite (the caller substitutes non-finite input).
    pub fn to_raw(&self, x: f64) -> (u64, bool) {
        let clamped = !(x >= self.min && x <= self.max);
        let x = if x.is_nan() {
            self.min
        } else {
            x.clamp(self.min, self.max)
        };
        let steps = (x - self.offset) / self.factor;
        // steps ≥ 0 because min ≥ offset; truncation of steps + 0.5 is round-half-up.
        let raw = if steps <= 0.0 {
            0
        } else {
            (steps + 0.5) as u64
        };
        (raw.min(self.raw_field_max()), clamped)
    }

    /// Raw to physical.
    pub fn to_physical(&self, raw: u64) -> f64 {
        raw as f64 * self.factor + self.offset
    }

    /// Reads the raw value from a payload.
    pub fn get(&self, data: &[u8; 8]) -> u64 {
        get_bits(data, self.start_bit, self.length)
    }

    /// Writes the raw value into a payload.
    pub fn put(&self, data: &mut [u8; 8], raw: u64) {
        put_bits(data, self.start_bit, self.length, raw)
    }
}

/// Reads `length` bits starting at `start_bit`, Intel byte order.
pub fn get_bits(data: &[u8; 8], start_bit: u8, length: u8) -> u64 {
    let word = u64::from_le_bytes(*data);
    let start = (start_bit as u32).min(63);
    let len = (length as u32).min(64 - start);
    if len == 0 {
        return 0;
    }
    let mask = if len == 64 {
        u64::MAX
    } else {
        (1u64 << len) - 1
    };
    (word >> start) & mask
}

/// Writes `length` bits of `raw` starting at `start_bit`, Intel byte order.
pub fn put_bits(data: &mut [u8; 8], start_bit: u8, length: u8, raw: u64) {
    let mut word = u64::from_le_bytes(*data);
    let start = (start_bit as u32).min(63);
    let len = (length as u32).min(64 - start);
    if len == 0 {
        return;
    }
    let mask = if len == 64 {
        u64::MAX
    } else {
        (1u64 << len) - 1
    };
    word = (word & !(mask << start)) | ((raw & mask) << start);
    *data = word.to_le_bytes();
}

/// XBR External Acceleration Demand (SPN 2920).
pub const SIG_XBR_ACCEL_DEMAND: SignalSpec = SignalSpec {
    name: "XBR_ExternalAccelerationDemand",
    start_bit: 0,
    length: 16,
    factor: 1.0 / 2048.0,
    offset: -15.687,
    min: -15.687,
    max: 15.687,
    unit: "m/s^2",
};
/// XBR EBI Mode (SPN 2914).
pub const SIG_XBR_EBI_MODE: SignalSpec = enum_signal("XBR_EBIMode", 16, 2);
/// XBR Priority (SPN 2915).
pub const SIG_XBR_PRIORITY: SignalSpec = enum_signal("XBR_Priority", 18, 2);
/// XBR Control Mode (SPN 2916).
pub const SIG_XBR_CONTROL_MODE: SignalSpec = enum_signal("XBR_ControlMode", 20, 2);
/// XBR Urgency (0.4 %/bit).
pub const SIG_XBR_URGENCY: SignalSpec = SignalSpec {
    name: "XBR_Urgency",
    start_bit: 24,
    length: 8,
    factor: 0.4,
    offset: 0.0,
    min: 0.0,
    max: 100.0,
    unit: "%",
};
/// XBR Message Counter (SPN 3189).
pub const SIG_XBR_COUNTER: SignalSpec = enum_signal("XBR_MessageCounter", 56, 4);
/// XBR Message Checksum (SPN 3188).
pub const SIG_XBR_CHECKSUM: SignalSpec = enum_signal("XBR_MessageChecksum", 60, 4);

/// Reference speed vRef.
pub const SIG_VREF: SignalSpec = SignalSpec {
    name: "VREF_ReferenceSpeed",
    start_bit: 0,
    length: 16,
    factor: 1.0 / 512.0,
    offset: -64.0,
    min: -64.0,
    max: -64.0 + RAW16_VALID_MAX as f64 / 512.0,
    unit: "m/s",
};
/// Actuation mode ([`ActuationMode`] as 0..=5).
pub const SIG_VREF_MODE: SignalSpec = enum_signal("VREF_ActuationMode", 16, 4);
/// VREF_CMD message counter.
pub const SIG_VREF_COUNTER: SignalSpec = enum_signal("VREF_MessageCounter", 48, 4);
/// VREF_CMD CRC-8.
pub const SIG_VREF_CRC: SignalSpec = enum_signal("VREF_MessageCrc", 56, 8);

/// Curvature demand c_d.
pub const SIG_CURVATURE: SignalSpec = SignalSpec {
    name: "CURV_CurvatureDemand",
    start_bit: 0,
    length: 16,
    factor: 1.0 / 16384.0,
    offset: -2.0,
    min: -2.0,
    max: -2.0 + RAW16_VALID_MAX as f64 / 16384.0,
    unit: "1/m",
};
/// CURV_CMD message counter.
pub const SIG_CURV_COUNTER: SignalSpec = enum_signal("CURV_MessageCounter", 48, 4);
/// CURV_CMD CRC-8.
pub const SIG_CURV_CRC: SignalSpec = enum_signal("CURV_MessageCrc", 56, 8);

const fn enum_signal(name: &'static str, start_bit: u8, length: u8) -> SignalSpec {
    SignalSpec {
        name,
        start_bit,
        length,
        factor: 1.0,
        offset: 0.0,
        min: 0.0,
        max: ((1u64 << length) - 1) as f64,
        unit: "",
    }
}

/// One message of the DBC: identifier, length and signals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MessageSpec {
    /// Name in `dbc/truck.dbc`.
    pub name: &'static str,
    /// 29-bit identifier.
    pub id: u32,
    /// Data length.
    pub len: u8,
    /// Every signal of the message.
    pub signals: &'static [SignalSpec],
}

/// The three command messages, as the DBC describes them.
pub const MESSAGES: [MessageSpec; FRAMES_PER_COMMAND] = [
    MessageSpec {
        name: "XBR",
        id: XBR_ID,
        len: 8,
        signals: &[
            SIG_XBR_ACCEL_DEMAND,
            SIG_XBR_EBI_MODE,
            SIG_XBR_PRIORITY,
            SIG_XBR_CONTROL_MODE,
            SIG_XBR_URGENCY,
            SIG_XBR_COUNTER,
            SIG_XBR_CHECKSUM,
        ],
    },
    MessageSpec {
        name: "VREF_CMD",
        id: VREF_ID,
        len: 8,
        signals: &[SIG_VREF, SIG_VREF_MODE, SIG_VREF_COUNTER, SIG_VREF_CRC],
    },
    MessageSpec {
        name: "CURV_CMD",
        id: CURVATURE_ID,
        len: 8,
        signals: &[SIG_CURVATURE, SIG_CURV_COUNTER, SIG_CURV_CRC],
    },
];

/// Which of the three command messages a frame is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum CommandMessage {
    /// XBR: brake demand.
    Xbr = 0,
    /// VREF_CMD: reference speed and actuation mode.
    VRef = 1,
    /// CURV_CMD: curvature demand.
    Curvature = 2,
}

impl CommandMessage {
    /// Index 0..3, the order of [`MESSAGES`] and of the encoder's output.
    pub const fn index(self) -> usize {
        self as usize
    }
}

/// Mode code on the wire (VREF_ActuationMode).
pub const fn mode_code(mode: ActuationMode) -> u8 {
    match mode {
        ActuationMode::Normal => 0,
        ActuationMode::Fallback => 1,
        ActuationMode::ControlledStop => 2,
        ActuationMode::Holding => 3,
        ActuationMode::SupervisorStop => 4,
        ActuationMode::NoPath => 5,
        ActuationMode::SupervisorEvade => 6,
    }
}

/// [`ActuationMode`] of a wire code, `None` for 7..=15.
pub const fn mode_from_code(code: u8) -> Option<ActuationMode> {
    match code {
        0 => Some(ActuationMode::Normal),
        1 => Some(ActuationMode::Fallback),
        2 => Some(ActuationMode::ControlledStop),
        3 => Some(ActuationMode::Holding),
        4 => Some(ActuationMode::SupervisorStop),
        5 => Some(ActuationMode::NoPath),
        6 => Some(ActuationMode::SupervisorEvade),
        _ => None,
    }
}

/// A command as it travels on the bus: what the ECU side gets back.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct CanCommand {
    /// Message counter of the tick (0..=15).
    pub counter: u8,
    /// Reference speed vRef [m/s].
    pub vref_mps: f64,
    /// Brake demand b_d [m/s²], ≥ 0.
    pub brake_demand_mps2: f64,
    /// Curvature demand c_d [1/m].
    pub curvature_demand_1pm: f64,
    /// How the controller produced the command.
    pub mode: ActuationMode,
}

impl CanCommand {
    /// The command as an [`Actuation`](crate::Actuation) with `header` and `tick` (what the
    /// plant applies when it takes its actuation from CAN).
    pub fn to_actuation(&self, header: Header, tick: u64) -> crate::Actuation {
        crate::Actuation {
            header,
            tick,
            vref_mps: self.vref_mps,
            brake_demand_mps2: self.brake_demand_mps2,
            curvature_demand_1pm: self.curvature_demand_1pm,
            mode: self.mode,
        }
    }

    /// True when the physical values and the mode are equal (the counter is not compared).
    pub fn same_values(&self, other: &CanCommand) -> bool {
        self.vref_mps == other.vref_mps
            && self.brake_demand_mps2 == other.brake_demand_mps2
            && self.curvature_demand_1pm == other.curvature_demand_1pm
            && self.mode == other.mode
    }
}

/// Brake demand b_d [m/s²] of an XBR External Acceleration Demand raw value and control mode
/// (the decoder's reading, and what [`quantised_command`] predicts it to be).
fn brake_from_xbr(accel_raw: u64, control_mode: u8) -> f64 {
    if control_mode == XBR_MODE_OVERRIDE_DISABLED {
        return 0.0;
    }
    let accel = SIG_XBR_ACCEL_DEMAND.to_physical(accel_raw);
    if accel < 0.0 {
        -accel
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identifiers_are_the_documented_ones() {
        assert_eq!(XBR_ID, 0x0C04_0B2A);
        assert_eq!(VREF_ID, 0x0CFF_102A);
        assert_eq!(CURVATURE_ID, 0x0CFF_112A);
        let x = J1939Id::from_raw(XBR_ID);
        assert_eq!(
            (x.priority, x.pgn, x.destination, x.source),
            (3, 0x0400, 0x0B, 0x2A)
        );
        let v = J1939Id::from_raw(VREF_ID);
        assert_eq!(
            (v.priority, v.pgn, v.destination, v.source),
            (3, 0xFF10, 0xFF, 0x2A)
        );
        // Layout guards: a change must be deliberate (bump PROTOCOL_VERSION).
        assert_eq!(core::mem::size_of::<CanFrame>(), 16);
        assert_eq!(core::mem::size_of::<CanBusFrame>(), 48);
    }

    #[test]
    fn crc8_j1850_check_value() {
        // The catalogue check value of CRC-8/SAE-J1850.
        assert_eq!(crc8_j1850(b"123456789"), 0x4B);
    }

    #[test]
    fn xbr_checksum_by_hand() {
        // data 01 02 03 04 05 06 07, counter 5, id 0x0C040B2A:
        // sum = 28 + 5 + (0x2A + 0x0B + 0x04 + 0x0C = 69) = 102 = 0x66; (0x6 + 0x66) & 0xF = 0xC.
        let d = [1, 2, 3, 4, 5, 6, 7, 0xAB];
        assert_eq!(xbr_checksum(0x0C04_0B2A, &d, 5), 0xC);
    }
}
