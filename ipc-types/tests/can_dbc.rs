//! `dbc/truck.dbc` versus the codec, signal by signal (issue 6, acceptance "DBC-versus-encoder").
//!
//! Three checks, so the two descriptions cannot drift apart:
//! 1. every DBC message and signal has the same id, length, start bit, size, byte order, sign,
//!    factor, offset, min, max and unit as [`ipc_types::can::MESSAGES`], and no side has extra;
//! 2. frames from the encoder, decoded with nothing but the DBC's definitions, give the
//!    commanded values (within half a step) and the documented constants;
//! 3. frames built with nothing but the DBC's definitions decode through `CommandDecoder` to the
//!    values the DBC says they hold.

use can_dbc::{ByteOrder, Dbc, MessageId, NumericValue, ValueType};
use ipc_types::can::*;
use ipc_types::{Actuation, ActuationMode};

fn dbc() -> Dbc {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../dbc/truck.dbc");
    let text = std::fs::read_to_string(path).expect("dbc/truck.dbc is readable");
    Dbc::try_from(text.as_str()).expect("dbc/truck.dbc parses")
}

fn num(v: NumericValue) -> f64 {
    match v {
        NumericValue::Uint(u) => u as f64,
        NumericValue::Int(i) => i as f64,
        NumericValue::Double(d) => d,
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1.0)
}

fn dbc_message(d: &Dbc, id: u32) -> &can_dbc::Message {
    d.messages
        .iter()
        .find(|m| m.id == MessageId::Extended(id))
        .unwrap_or_else(|| panic!("no DBC message with extended id {id:08X}"))
}

/// Decodes a signal of `frame` using only the DBC's definition.
fn dbc_physical(d: &Dbc, frame: &CanFrame, name: &str) -> f64 {
    let s = d
        .signal_by_name(MessageId::Extended(frame.id), name)
        .unwrap_or_else(|| panic!("no signal {name}"));
    assert_eq!(s.byte_order, ByteOrder::LittleEndian);
    let word = u64::from_le_bytes(frame.data);
    let raw = (word >> s.start_bit) & ((1u64 << s.size) - 1);
    raw as f64 * s.factor + s.offset
}

/// Writes a physical value into `data` using only the DBC's definition.
fn dbc_put(d: &Dbc, id: u32, data: &mut [u8; 8], name: &str, phys: f64) {
    let s = d.signal_by_name(MessageId::Extended(id), name).unwrap();
    let raw = ((phys - s.offset) / s.factor).round() as u64;
    let mask = (1u64 << s.size) - 1;
    assert!(raw <= mask, "{name}: {phys} does not fit");
    let mut word = u64::from_le_bytes(*data);
    word = (word & !(mask << s.start_bit)) | (raw << s.start_bit);
    *data = word.to_le_bytes();
}

#[test]
fn dbc_and_codec_describe_the_same_layout() {
    let d = dbc();
    assert_eq!(d.messages.len(), MESSAGES.len(), "DBC has extra messages");
    let nodes: Vec<&str> = d.nodes.iter().map(|n| n.0.as_str()).collect();
    for n in ["Controller", "BrakeController", "TruckEcu"] {
        assert!(nodes.contains(&n), "BU_ lacks {n}");
    }
    for spec in &MESSAGES {
        let m = dbc_message(&d, spec.id);
        assert_eq!(m.name, spec.name);
        assert_eq!(m.size, spec.len as u64);
        assert_eq!(m.transmitter.as_deref(), Some("Controller"));
        assert!(
            d.message_comment(m.id).is_some(),
            "{} has no CM_",
            spec.name
        );
        assert_eq!(
            m.signals.len(),
            spec.signals.len(),
            "{}: signal count",
            spec.name
        );
        for sig in spec.signals {
            let s = d
                .signal_by_name(m.id, sig.name)
                .unwrap_or_else(|| panic!("{}: DBC lacks {}", spec.name, sig.name));
            assert_eq!(s.start_bit, sig.start_bit as u64, "{} start bit", sig.name);
            assert_eq!(s.size, sig.length as u64, "{} length", sig.name);
            assert_eq!(
                s.byte_order,
                ByteOrder::LittleEndian,
                "{} byte order",
                sig.name
            );
            assert_eq!(s.value_type, ValueType::Unsigned, "{} sign", sig.name);
            assert!(
                close(s.factor, sig.factor),
                "{} factor {} vs {}",
                sig.name,
                s.factor,
                sig.factor
            );
            assert!(close(s.offset, sig.offset), "{} offset", sig.name);
            assert!(
                close(num(s.min), sig.min),
                "{} min {:?} vs {}",
                sig.name,
                s.min,
                sig.min
            );
            assert!(
                close(num(s.max), sig.max),
                "{} max {:?} vs {}",
                sig.name,
                s.max,
                sig.max
            );
            assert_eq!(s.unit, sig.unit, "{} unit", sig.name);
            assert!(
                d.signal_comment(m.id, sig.name).is_some(),
                "{} has no CM_",
                sig.name
            );
        }
    }
    // The mode's value table names are the ActuationMode variants.
    let vt = d
        .value_descriptions_for_signal(MessageId::Extended(VREF_ID), "VREF_ActuationMode")
        .expect("VAL_ for VREF_ActuationMode");
    for code in 0..16u8 {
        if let Some(mode) = mode_from_code(code) {
            let name = vt.iter().find(|v| v.id == code as i64).unwrap();
            assert_eq!(name.description, format!("{mode:?}"));
        }
    }
    let vt = d
        .value_descriptions_for_signal(MessageId::Extended(XBR_ID), "XBR_ControlMode")
        .unwrap();
    let name = |code: u8| &vt.iter().find(|v| v.id == code as i64).unwrap().description;
    assert_eq!(name(XBR_MODE_OVERRIDE_DISABLED), "OverrideDisabled");
    assert_eq!(name(XBR_MODE_MAXIMUM), "AccelerationControlMaximum");
}

fn commands() -> Vec<Actuation> {
    let mut v = Vec::new();
    let modes = [
        ActuationMode::Normal,
        ActuationMode::Fallback,
        ActuationMode::ControlledStop,
        ActuationMode::Holding,
        ActuationMode::SupervisorStop,
        ActuationMode::NoPath,
        ActuationMode::SupervisorEvade,
    ];
    for i in 0..=200 {
        let s = i as f64 / 200.0;
        v.push(Actuation {
            vref_mps: -2.78 + s * (22.22 + 2.78),
            brake_demand_mps2: 6.0 * s,
            curvature_demand_1pm: -0.17 + 0.34 * (1.0 - s),
            mode: modes[i % modes.len()],
            ..Actuation::default()
        });
    }
    v
}

#[test]
fn encoder_frames_decoded_with_the_dbc_give_the_commands() {
    let d = dbc();
    let mut enc = CommandEncoder::new();
    let mut frames = [CanFrame::default(); FRAMES_PER_COMMAND];
    for (k, a) in commands().iter().enumerate() {
        let rep = enc.encode(a, &mut frames);
        assert_eq!(rep.clamped, 0);
        let counter = (k % 16) as f64;
        for f in &frames {
            let m = dbc_message(&d, f.id);
            assert_eq!(f.len as u64, m.size);
            assert!(f.is_extended());
        }
        let [xbr, vref, curv] = frames;
        let step = |f: &CanFrame, n: &str| {
            d.signal_by_name(MessageId::Extended(f.id), n)
                .unwrap()
                .factor
        };
        let dem = dbc_physical(&d, &xbr, "XBR_ExternalAccelerationDemand");
        assert!(
            (dem + a.brake_demand_mps2).abs()
                <= 0.5 * step(&xbr, "XBR_ExternalAccelerationDemand") + 1e-12,
            "XBR demand {dem} for b_d {}",
            a.brake_demand_mps2
        );
        let braking = a.brake_demand_mps2 > 0.5 / 2048.0;
        assert_eq!(
            dbc_physical(&d, &xbr, "XBR_ControlMode"),
            if braking { 2.0 } else { 0.0 }
        );
        assert_eq!(
            dbc_physical(&d, &xbr, "XBR_Urgency"),
            if braking { 100.0 } else { 0.0 }
        );
        assert_eq!(dbc_physical(&d, &xbr, "XBR_EBIMode"), 2.0);
        assert_eq!(dbc_physical(&d, &xbr, "XBR_Priority"), 1.0);
        assert_eq!(dbc_physical(&d, &xbr, "XBR_MessageCounter"), counter);
        assert_eq!(
            dbc_physical(&d, &xbr, "XBR_MessageChecksum"),
            xbr_checksum(xbr.id, &xbr.data, k as u8) as f64
        );
        let v = dbc_physical(&d, &vref, "VREF_ReferenceSpeed");
        assert!((v - a.vref_mps).abs() <= 0.5 * step(&vref, "VREF_ReferenceSpeed") + 1e-12);
        assert_eq!(
            dbc_physical(&d, &vref, "VREF_ActuationMode"),
            mode_code(a.mode) as f64
        );
        assert_eq!(dbc_physical(&d, &vref, "VREF_MessageCounter"), counter);
        assert_eq!(
            dbc_physical(&d, &vref, "VREF_MessageCrc"),
            command_crc(vref.id, &vref.data) as f64
        );
        let c = dbc_physical(&d, &curv, "CURV_CurvatureDemand");
        assert!(
            (c - a.curvature_demand_1pm).abs() <= 0.5 * step(&curv, "CURV_CurvatureDemand") + 1e-12
        );
        assert_eq!(dbc_physical(&d, &curv, "CURV_MessageCounter"), counter);
        assert_eq!(
            dbc_physical(&d, &curv, "CURV_MessageCrc"),
            command_crc(curv.id, &curv.data) as f64
        );
    }
}

#[test]
fn frames_built_from_the_dbc_decode_to_the_dbc_values() {
    let d = dbc();
    let mut dec = CommandDecoder::new();
    for (k, a) in commands().iter().enumerate() {
        let counter = (k % 16) as u8;
        let braking = a.brake_demand_mps2 > 0.0;

        let mut x = [0xFFu8; 8];
        dbc_put(
            &d,
            XBR_ID,
            &mut x,
            "XBR_ExternalAccelerationDemand",
            -a.brake_demand_mps2,
        );
        dbc_put(&d, XBR_ID, &mut x, "XBR_EBIMode", 2.0);
        dbc_put(&d, XBR_ID, &mut x, "XBR_Priority", 1.0);
        dbc_put(
            &d,
            XBR_ID,
            &mut x,
            "XBR_ControlMode",
            if braking { 2.0 } else { 0.0 },
        );
        dbc_put(&d, XBR_ID, &mut x, "XBR_Urgency", 100.0);
        dbc_put(&d, XBR_ID, &mut x, "XBR_MessageCounter", counter as f64);
        let cs = xbr_checksum(XBR_ID, &x, counter);
        dbc_put(&d, XBR_ID, &mut x, "XBR_MessageChecksum", cs as f64);
        let xbr = CanFrame::extended(XBR_ID, &x).unwrap();

        let mut v = [0xFFu8; 8];
        dbc_put(&d, VREF_ID, &mut v, "VREF_ReferenceSpeed", a.vref_mps);
        dbc_put(
            &d,
            VREF_ID,
            &mut v,
            "VREF_ActuationMode",
            mode_code(a.mode) as f64,
        );
        dbc_put(&d, VREF_ID, &mut v, "VREF_MessageCounter", counter as f64);
        let crc = command_crc(VREF_ID, &v);
        dbc_put(&d, VREF_ID, &mut v, "VREF_MessageCrc", crc as f64);
        let vref = CanFrame::extended(VREF_ID, &v).unwrap();

        let mut c = [0xFFu8; 8];
        dbc_put(
            &d,
            CURVATURE_ID,
            &mut c,
            "CURV_CurvatureDemand",
            a.curvature_demand_1pm,
        );
        dbc_put(
            &d,
            CURVATURE_ID,
            &mut c,
            "CURV_MessageCounter",
            counter as f64,
        );
        let crc = command_crc(CURVATURE_ID, &c);
        dbc_put(&d, CURVATURE_ID, &mut c, "CURV_MessageCrc", crc as f64);
        let curv = CanFrame::extended(CURVATURE_ID, &c).unwrap();

        assert!(dec.decode(&xbr).unwrap().command.is_none());
        assert!(dec.decode(&vref).unwrap().command.is_none());
        let cmd = dec
            .decode(&curv)
            .unwrap()
            .command
            .expect("complete after 3 frames");
        assert_eq!(cmd.counter, counter);
        assert_eq!(cmd.mode, a.mode);
        let want_brake = if braking {
            -dbc_physical(&d, &xbr, "XBR_ExternalAccelerationDemand")
        } else {
            0.0
        };
        assert!(close(cmd.brake_demand_mps2, want_brake.max(0.0)));
        assert!(close(
            cmd.vref_mps,
            dbc_physical(&d, &vref, "VREF_ReferenceSpeed")
        ));
        assert!(close(
            cmd.curvature_demand_1pm,
            dbc_physical(&d, &curv, "CURV_CurvatureDemand")
        ));
    }
    assert_eq!(dec.errors().total(), 0);
}

/// Writes a sample log to the test's temporary directory for checking by hand with cantools
/// (`python3 -m cantools decode dbc/truck.dbc < FILE`).
#[test]
fn sample_log_for_external_tools() {
    let mut enc = CommandEncoder::new();
    let mut frames = [CanFrame::default(); FRAMES_PER_COMMAND];
    let mut out = String::new();
    let mut line = CandumpLine::new();
    for (k, a) in commands().iter().enumerate().take(8) {
        enc.encode(a, &mut frames);
        for f in &frames {
            line.format(k as u64 * 20_000_000, "vcan0", f).unwrap();
            out.push_str(line.as_str());
            out.push('\n');
        }
    }
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("sample_can.log");
    std::fs::write(&path, out).unwrap();
    println!("sample log: {}", path.display());
}
