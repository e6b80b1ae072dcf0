//! Round trip of every command signal over its whole range through the encoder and the decoder,
//! clamping and non-finite handling, and the decoder's typed errors (issue 6).

use ipc_types::can::*;
use ipc_types::{Actuation, ActuationMode};

/// Deterministic xorshift64* so the test needs no extra crate.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn act(vref: f64, brake: f64, curv: f64, mode: ActuationMode) -> Actuation {
    Actuation {
        vref_mps: vref,
        brake_demand_mps2: brake,
        curvature_demand_1pm: curv,
        mode,
        ..Actuation::default()
    }
}

/// Encodes and decodes one command; returns the report and the decoded command.
fn round_trip(
    enc: &mut CommandEncoder,
    dec: &mut CommandDecoder,
    a: &Actuation,
) -> (EncodeReport, CanCommand) {
    let mut frames = [CanFrame::default(); FRAMES_PER_COMMAND];
    let rep = enc.encode(a, &mut frames);
    let mut out = None;
    for (i, f) in frames.iter().enumerate() {
        let d = dec
            .decode(f)
            .unwrap_or_else(|e| panic!("frame {i} of {a:?}: {e}"));
        assert_eq!(d.counter, rep.counter);
        if i < FRAMES_PER_COMMAND - 1 {
            assert!(d.command.is_none(), "complete before the last frame");
        } else {
            out = d.command;
        }
    }
    (rep, out.expect("the third frame completes the command"))
}

const VREF_RANGE: (f64, f64) = (-64.0, -64.0 + 64255.0 / 512.0);
const CURV_RANGE: (f64, f64) = (-2.0, -2.0 + 64255.0 / 16384.0);

#[test]
fn every_signal_round_trips_over_its_whole_range_within_half_a_step() {
    let mut enc = CommandEncoder::new();
    let mut dec = CommandDecoder::new();
    let mut rng = Rng(0x5EED_CAFE);
    let modes = [
        ActuationMode::Normal,
        ActuationMode::Fallback,
        ActuationMode::ControlledStop,
        ActuationMode::Holding,
        ActuationMode::SupervisorStop,
        ActuationMode::NoPath,
        ActuationMode::SupervisorEvade,
    ];
    let (hv, hb, hc) = (
        0.5 * SIG_VREF.factor,
        0.5 * SIG_XBR_ACCEL_DEMAND.factor,
        0.5 * SIG_CURVATURE.factor,
    );
    let eps = 1e-9;
    let n = 60_000;
    for k in 0..n {
        // Ends of every range first, then random points inside.
        let (v, b, c) = match k {
            0 => (VREF_RANGE.0, 0.0, CURV_RANGE.0),
            1 => (VREF_RANGE.1, BRAKE_DEMAND_MAX_MPS2, CURV_RANGE.1),
            2 => (0.0, 0.5 * hb, 0.0),
            3 => (-2.78, 6.0, -0.17),
            4 => (22.22, 1e-9, 0.17),
            _ => (
                rng.uniform(VREF_RANGE.0, VREF_RANGE.1),
                rng.uniform(0.0, BRAKE_DEMAND_MAX_MPS2),
                rng.uniform(CURV_RANGE.0, CURV_RANGE.1),
            ),
        };
        let mode = modes[k % modes.len()];
        let (rep, got) = round_trip(&mut enc, &mut dec, &act(v, b, c, mode));
        assert_eq!(
            (rep.clamped, rep.non_finite),
            (0, 0),
            "in range: {v} {b} {c}"
        );
        assert!(
            (got.vref_mps - v).abs() <= hv + eps,
            "vref {v} -> {}",
            got.vref_mps
        );
        assert!(
            (got.brake_demand_mps2 - b).abs() <= hb + eps,
            "brake {b} -> {}",
            got.brake_demand_mps2
        );
        assert!(got.brake_demand_mps2 >= 0.0);
        assert!(
            (got.curvature_demand_1pm - c).abs() <= hc + eps,
            "curvature {c} -> {}",
            got.curvature_demand_1pm
        );
        assert_eq!(got.mode, mode);
        assert_eq!(got.counter, (k % 16) as u8, "counter wraps mod 16");
        assert!(got.same_values(&quantised_command(&act(v, b, c, mode), 0)));
    }
    assert_eq!(dec.commands(), n as u64);
    assert_eq!(dec.errors().total(), 0);
    // Zero is exact on both signed signals, so a standing, straight truck reads back exactly.
    let (_, z) = round_trip(
        &mut enc,
        &mut dec,
        &act(0.0, 0.0, 0.0, ActuationMode::Holding),
    );
    assert_eq!(
        (z.vref_mps, z.brake_demand_mps2, z.curvature_demand_1pm),
        (0.0, 0.0, 0.0)
    );
}

#[test]
fn out_of_range_values_are_clamped_and_counted_never_wrapped() {
    let mut enc = CommandEncoder::new();
    let mut dec = CommandDecoder::new();
    let n = ActuationMode::Normal;
    let cases = [
        // (input, expected decoded vref/brake/curv, clamped count)
        ((100.0, 0.0, 0.0), (VREF_RANGE.1, 0.0, 0.0), 1),
        ((-100.0, 0.0, 0.0), (VREF_RANGE.0, 0.0, 0.0), 1),
        ((0.0, -1.0, 0.0), (0.0, 0.0, 0.0), 1),
        ((0.0, 20.0, 0.0), (0.0, BRAKE_DEMAND_MAX_MPS2, 0.0), 1),
        ((0.0, 0.0, 5.0), (0.0, 0.0, CURV_RANGE.1), 1),
        ((0.0, 0.0, -5.0), (0.0, 0.0, CURV_RANGE.0), 1),
        (
            (1e9, 1e9, -1e9),
            (VREF_RANGE.1, BRAKE_DEMAND_MAX_MPS2, CURV_RANGE.0),
            3,
        ),
    ];
    let mut total = 0u64;
    for ((v, b, c), (ev, eb, ec), clamped) in cases {
        let (rep, got) = round_trip(&mut enc, &mut dec, &act(v, b, c, n));
        assert_eq!(rep.clamped, clamped, "{v} {b} {c}");
        assert_eq!(rep.non_finite, 0);
        total += clamped as u64;
        assert!((got.vref_mps - ev).abs() < 1e-9, "{v} -> {}", got.vref_mps);
        assert!(
            (got.brake_demand_mps2 - eb).abs() < 1e-9,
            "{b} -> {}",
            got.brake_demand_mps2
        );
        assert!(
            (got.curvature_demand_1pm - ec).abs() < 1e-9,
            "{c} -> {}",
            got.curvature_demand_1pm
        );
    }
    assert_eq!(enc.totals().clamped, total);
}

#[test]
fn non_finite_values_become_the_safe_values_and_are_counted() {
    let mut enc = CommandEncoder::new();
    let mut dec = CommandDecoder::new();
    let (rep, got) = round_trip(
        &mut enc,
        &mut dec,
        &act(f64::NAN, f64::NAN, f64::NAN, ActuationMode::Normal),
    );
    assert_eq!((rep.non_finite, rep.clamped), (3, 0));
    assert_eq!(got.vref_mps, 0.0);
    assert!((got.brake_demand_mps2 - NON_FINITE_BRAKE_DEMAND_MPS2).abs() <= 0.5 / 2048.0);
    assert_eq!(got.curvature_demand_1pm, 0.0);
    let (rep, got) = round_trip(
        &mut enc,
        &mut dec,
        &act(
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            ActuationMode::Normal,
        ),
    );
    assert_eq!(rep.non_finite, 3);
    assert_eq!(got.vref_mps, 0.0);
    assert_eq!(got.curvature_demand_1pm, 0.0);
    assert_eq!(enc.totals().non_finite, 6);
}

fn frames_for(enc: &mut CommandEncoder, v: f64) -> [CanFrame; FRAMES_PER_COMMAND] {
    let mut f = [CanFrame::default(); FRAMES_PER_COMMAND];
    enc.encode(&act(v, 1.0, 0.01, ActuationMode::Normal), &mut f);
    f
}

#[test]
fn the_decoder_names_every_failure() {
    let mut enc = CommandEncoder::new();
    let mut dec = CommandDecoder::new();
    let t0 = frames_for(&mut enc, 1.0);
    for f in &t0 {
        dec.decode(f).unwrap();
    }
    // A repeated frame.
    assert!(matches!(
        dec.decode(&t0[1]),
        Err(DecodeError::RepeatedCounter {
            message: CommandMessage::VRef,
            counter: 0
        })
    ));
    // A corrupted checksum on each message.
    let t1 = frames_for(&mut enc, 2.0);
    for (i, m) in [
        CommandMessage::Xbr,
        CommandMessage::VRef,
        CommandMessage::Curvature,
    ]
    .into_iter()
    .enumerate()
    {
        let mut bad = t1[i];
        bad.data[7] ^= 0x10;
        assert!(
            matches!(dec.decode(&bad), Err(DecodeError::BadChecksum { message, .. }) if message == m)
        );
    }
    // The intact frames are still accepted: a rejected checksum changes no state.
    for f in &t1[..2] {
        assert!(dec.decode(f).unwrap().command.is_none());
    }
    assert!(dec.decode(&t1[2]).unwrap().command.is_some());
    // A lost tick: counter jump, then the receiver is in step again.
    let _lost = frames_for(&mut enc, 3.0);
    let t3 = frames_for(&mut enc, 4.0);
    assert!(matches!(
        dec.decode(&t3[0]),
        Err(DecodeError::CounterJump {
            message: CommandMessage::Xbr,
            expected: 2,
            found: 3
        })
    ));
    let t4 = frames_for(&mut enc, 5.0);
    for f in &t3[1..] {
        assert!(matches!(
            dec.decode(f),
            Err(DecodeError::CounterJump { .. })
        ));
    }
    let mut last = None;
    for f in &t4 {
        last = dec.decode(f).unwrap().command;
    }
    assert!((last.unwrap().vref_mps - 5.0).abs() < 1e-9);

    // Malformed frames.
    let mut std = t4[0];
    std.flags = 0;
    std.id = 0x123;
    assert_eq!(dec.decode(&std), Err(DecodeError::NotExtended));
    let mut rtr = t4[0];
    rtr.flags |= CAN_FLAG_REMOTE;
    assert_eq!(dec.decode(&rtr), Err(DecodeError::RemoteFrame));
    let mut err = t4[0];
    err.flags |= CAN_FLAG_ERROR;
    assert_eq!(dec.decode(&err), Err(DecodeError::ErrorFrame));
    let mut wide = t4[0];
    wide.id |= 0x2000_0000;
    assert!(matches!(
        dec.decode(&wide),
        Err(DecodeError::InvalidId { .. })
    ));
    let other = CanFrame::extended(0x18FE_F100, &[0; 8]).unwrap();
    assert!(matches!(
        dec.decode(&other),
        Err(DecodeError::UnknownId { id: 0x18FE_F100 })
    ));
    let mut sa = t4[1];
    sa.id = (sa.id & !0xFF) | 0x27;
    assert_eq!(
        dec.decode(&sa),
        Err(DecodeError::WrongSource { source: 0x27 })
    );
    let mut da = t4[0];
    da.id = J1939Id::pdu1(3, PGN_XBR, 0x33, CONTROLLER_SA).raw();
    assert_eq!(
        dec.decode(&da),
        Err(DecodeError::WrongDestination { destination: 0x33 })
    );
    let mut short = t4[2];
    short.len = 7;
    assert!(matches!(
        dec.decode(&short),
        Err(DecodeError::BadLength { len: 7, .. })
    ));
    // A "not available" speed with a valid CRC and the next counter.
    let t5 = frames_for(&mut enc, 6.0);
    let mut na = t5[1];
    SIG_VREF.put(&mut na.data, 0xFFFF);
    let crc = command_crc(na.id, &na.data);
    SIG_VREF_CRC.put(&mut na.data, crc as u64);
    assert!(matches!(
        dec.decode(&na),
        Err(DecodeError::InvalidSignal {
            signal: "VREF_ReferenceSpeed",
            raw: 0xFFFF,
            ..
        })
    ));

    let e = dec.errors();
    assert_eq!(e.get(DecodeErrorKind::RepeatedCounter), 1);
    assert_eq!(e.get(DecodeErrorKind::BadChecksum), 3);
    assert_eq!(e.get(DecodeErrorKind::CounterJump), 3);
    for k in [
        DecodeErrorKind::NotExtended,
        DecodeErrorKind::RemoteFrame,
        DecodeErrorKind::ErrorFrame,
        DecodeErrorKind::InvalidId,
        DecodeErrorKind::UnknownId,
        DecodeErrorKind::WrongSource,
        DecodeErrorKind::WrongDestination,
        DecodeErrorKind::BadLength,
        DecodeErrorKind::InvalidSignal,
    ] {
        assert_eq!(e.get(k), 1, "{k:?}");
    }
    assert_eq!(e.total(), 16);
}

#[test]
fn candump_lines_round_trip_every_command_frame() {
    let mut enc = CommandEncoder::new();
    let mut frames = [CanFrame::default(); FRAMES_PER_COMMAND];
    let mut line = CandumpLine::new();
    let mut rng = Rng(7);
    for k in 0..2_000u64 {
        let a = act(
            rng.uniform(-3.0, 23.0),
            rng.uniform(0.0, 6.0),
            rng.uniform(-0.2, 0.2),
            ActuationMode::Normal,
        );
        enc.encode(&a, &mut frames);
        let t_ns = k * 20_000_000;
        for f in &frames {
            line.format(t_ns, "vcan0", f).unwrap();
            let r = parse_candump_line(line.as_str()).unwrap();
            assert_eq!((r.t_ns, r.iface, r.frame), (t_ns, "vcan0", *f));
        }
    }
}
