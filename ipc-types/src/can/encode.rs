//! The encoder: one [`Actuation`](crate::Actuation) → the three frames of a tick (see the
//! module doc of [`super`] for the layout, the counter and the handling of out-of-range and
//! non-finite values). Its items are re-exported from [`super`].

#[cfg(doc)]
use super::MESSAGES;
use super::{
    brake_from_xbr, command_crc, mode_code, mode_from_code, xbr_checksum, CanCommand, CanFrame,
    BRAKE_DEMAND_MAX_MPS2, CAN_FLAG_EXTENDED, CURVATURE_ID, FRAMES_PER_COMMAND,
    NON_FINITE_BRAKE_DEMAND_MPS2, SIG_CURVATURE, SIG_CURV_COUNTER, SIG_CURV_CRC, SIG_VREF,
    SIG_VREF_COUNTER, SIG_VREF_CRC, SIG_VREF_MODE, SIG_XBR_ACCEL_DEMAND, SIG_XBR_CHECKSUM,
    SIG_XBR_CONTROL_MODE, SIG_XBR_COUNTER, SIG_XBR_EBI_MODE, SIG_XBR_PRIORITY, SIG_XBR_URGENCY,
    VREF_ID, XBR_EBI_ALLOWED, XBR_ID, XBR_MODE_MAXIMUM, XBR_MODE_OVERRIDE_DISABLED,
    XBR_PRIORITY_HIGH, XBR_URGENCY_FULL,
};
use crate::ActuationMode;

/// What encoding one command did to its input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EncodeReport {
    /// Signals whose finite value lay outside the signal's range and were clamped.
    pub clamped: u8,
    /// Signals that were NaN or infinite and replaced by their safe value.
    pub non_finite: u8,
    /// Counter written into the frames.
    pub counter: u8,
}

/// Running totals of a [`CommandEncoder`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EncoderTotals {
    /// Commands encoded.
    pub commands: u64,
    /// Clamped signals.
    pub clamped: u64,
    /// Non-finite signals.
    pub non_finite: u64,
}

/// Turns [`Actuation`](crate::Actuation) commands into the three frames of a tick.
///
/// # Memory allocation
/// None, here or in [`CommandEncoder::encode`].
#[derive(Debug, Clone, Default)]
pub struct CommandEncoder {
    counter: u8,
    totals: EncoderTotals,
}

/// Quantised physical values of one command and what clamping they needed.
#[derive(Debug, Clone, Copy)]
struct RawCommand {
    accel_raw: u64,
    braking: bool,
    vref_raw: u64,
    curv_raw: u64,
    mode: u8,
    clamped: u8,
    non_finite: u8,
}

fn quantise(
    vref_mps: f64,
    brake_demand_mps2: f64,
    curvature_1pm: f64,
    mode: ActuationMode,
) -> RawCommand {
    let mut clamped = 0u8;
    let mut non_finite = 0u8;
    let mut finite_or = |x: f64, safe: f64| {
        if x.is_finite() {
            x
        } else {
            non_finite += 1;
            safe
        }
    };
    let vref = finite_or(vref_mps, 0.0);
    let brake = finite_or(brake_demand_mps2, NON_FINITE_BRAKE_DEMAND_MPS2);
    let curv = finite_or(curvature_1pm, 0.0);

    let (vref_raw, c) = SIG_VREF.to_raw(vref);
    clamped += c as u8;
    let (curv_raw, c) = SIG_CURVATURE.to_raw(curv);
    clamped += c as u8;
    let brake_c = brake.clamp(0.0, BRAKE_DEMAND_MAX_MPS2);
    clamped += (brake_c != brake) as u8;
    let (accel_raw, _) = SIG_XBR_ACCEL_DEMAND.to_raw(-brake_c);
    // b_d rounded to the XBR's step: braking exactly when the demand on the wire is below zero.
    let zero_raw = SIG_XBR_ACCEL_DEMAND.to_raw(0.0).0;
    RawCommand {
        accel_raw,
        braking: accel_raw < zero_raw,
        vref_raw,
        curv_raw,
        mode: mode_code(mode),
        clamped,
        non_finite,
    }
}

impl CommandEncoder {
    /// An encoder whose first command carries counter 0.
    pub const fn new() -> Self {
        Self {
            counter: 0,
            totals: EncoderTotals {
                commands: 0,
                clamped: 0,
                non_finite: 0,
            },
        }
    }

    /// Counter the next command will carry.
    pub const fn next_counter(&self) -> u8 {
        self.counter
    }

    /// Totals since construction.
    pub const fn totals(&self) -> EncoderTotals {
        self.totals
    }

    /// Encodes one command into `out` = [XBR, VREF_CMD, CURV_CMD] (the order of [`MESSAGES`])
    /// and advances the counter.
    pub fn encode(
        &mut self,
        cmd: &crate::Actuation,
        out: &mut [CanFrame; FRAMES_PER_COMMAND],
    ) -> EncodeReport {
        self.encode_values(
            cmd.vref_mps,
            cmd.brake_demand_mps2,
            cmd.curvature_demand_1pm,
            cmd.mode,
            out,
        )
    }

    /// As [`CommandEncoder::encode`], from the values themselves.
    pub fn encode_values(
        &mut self,
        vref_mps: f64,
        brake_demand_mps2: f64,
        curvature_demand_1pm: f64,
        mode: ActuationMode,
        out: &mut [CanFrame; FRAMES_PER_COMMAND],
    ) -> EncodeReport {
        let q = quantise(vref_mps, brake_demand_mps2, curvature_demand_1pm, mode);
        let counter = self.counter;

        // XBR
        let mut d = [0xFFu8; 8];
        SIG_XBR_ACCEL_DEMAND.put(&mut d, q.accel_raw);
        SIG_XBR_EBI_MODE.put(&mut d, XBR_EBI_ALLOWED as u64);
        SIG_XBR_PRIORITY.put(&mut d, XBR_PRIORITY_HIGH as u64);
        let (ctrl, urgency) = if q.braking {
            (XBR_MODE_MAXIMUM, XBR_URGENCY_FULL)
        } else {
            (XBR_MODE_OVERRIDE_DISABLED, 0)
        };
        SIG_XBR_CONTROL_MODE.put(&mut d, ctrl as u64);
        SIG_XBR_URGENCY.put(&mut d, urgency as u64);
        SIG_XBR_COUNTER.put(&mut d, counter as u64);
        let cs = xbr_checksum(XBR_ID, &d, counter);
        SIG_XBR_CHECKSUM.put(&mut d, cs as u64);
        out[0] = data_frame(XBR_ID, d);

        // VREF_CMD
        let mut d = [0xFFu8; 8];
        SIG_VREF.put(&mut d, q.vref_raw);
        SIG_VREF_MODE.put(&mut d, q.mode as u64);
        SIG_VREF_COUNTER.put(&mut d, counter as u64);
        let crc = command_crc(VREF_ID, &d);
        SIG_VREF_CRC.put(&mut d, crc as u64);
        out[1] = data_frame(VREF_ID, d);

        // CURV_CMD
        let mut d = [0xFFu8; 8];
        SIG_CURVATURE.put(&mut d, q.curv_raw);
        SIG_CURV_COUNTER.put(&mut d, counter as u64);
        let crc = command_crc(CURVATURE_ID, &d);
        SIG_CURV_CRC.put(&mut d, crc as u64);
        out[2] = data_frame(CURVATURE_ID, d);

        self.counter = (counter + 1) & 0x0F;
        self.totals.commands += 1;
        self.totals.clamped += q.clamped as u64;
        self.totals.non_finite += q.non_finite as u64;
        EncodeReport {
            clamped: q.clamped,
            non_finite: q.non_finite,
            counter,
        }
    }
}

fn data_frame(id: u32, data: [u8; 8]) -> CanFrame {
    CanFrame {
        id,
        len: 8,
        flags: CAN_FLAG_EXTENDED,
        reserved: [0; 2],
        data,
    }
}

/// What a receiver gets for `cmd` (with `counter`) after encoding and decoding: the values
/// rounded to the wire's steps, clamped, non-finite values replaced. Compare logs with this.
pub fn quantised_command(cmd: &crate::Actuation, counter: u8) -> CanCommand {
    let q = quantise(
        cmd.vref_mps,
        cmd.brake_demand_mps2,
        cmd.curvature_demand_1pm,
        cmd.mode,
    );
    CanCommand {
        counter: counter & 0x0F,
        vref_mps: SIG_VREF.to_physical(q.vref_raw),
        brake_demand_mps2: brake_from_xbr(
            q.accel_raw,
            if q.braking {
                XBR_MODE_MAXIMUM
            } else {
                XBR_MODE_OVERRIDE_DISABLED
            },
        ),
        curvature_demand_1pm: SIG_CURVATURE.to_physical(q.curv_raw),
        mode: mode_from_code(q.mode).unwrap_or_default(),
    }
}
