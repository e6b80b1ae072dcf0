//! ECU behaviour (issue 6, acceptance): frames dropped for three periods give no command (the
//! plant's controlled stop), two do not; a corrupted checksum is rejected and counted.

use ipc_types::can::{CanFrame, CommandEncoder, DecodeErrorKind, FRAMES_PER_COMMAND};
use ipc_types::{Actuation, ActuationMode};
use plant_sim::ecu::{Ecu, ECU_TIMEOUT_PERIODS};

const P: u64 = 20_000_000;

fn frames(enc: &mut CommandEncoder, k: u64) -> [CanFrame; FRAMES_PER_COMMAND] {
    let a = Actuation {
        vref_mps: 5.0 + k as f64 * 0.01,
        brake_demand_mps2: 0.0,
        curvature_demand_1pm: 0.02,
        mode: ActuationMode::Normal,
        ..Actuation::default()
    };
    let mut f = [CanFrame::default(); FRAMES_PER_COMMAND];
    enc.encode(&a, &mut f);
    f
}

/// Runs ticks 0..n; `deliver(k)` says whether tick k's frames reach the ECU; returns
/// whether the ECU had a command at each tick (asked after that tick's frames).
fn run(n: u64, deliver: impl Fn(u64) -> bool) -> (Vec<bool>, Ecu) {
    let mut enc = CommandEncoder::new();
    let mut ecu = Ecu::new(P);
    let mut have = Vec::new();
    for k in 0..n {
        let f = frames(&mut enc, k);
        if deliver(k) {
            for fr in &f {
                let _ = ecu.on_frame(k * P, fr);
            }
        }
        have.push(ecu.command(k * P).is_some());
    }
    (have, ecu)
}

#[test]
fn three_dropped_periods_stop_the_truck_two_do_not() {
    assert_eq!(ECU_TIMEOUT_PERIODS, 3);
    let (have, ecu) = run(30, |k| !(11..=13).contains(&k));
    assert!(have[..11].iter().all(|h| *h));
    assert!(
        have[11] && have[12],
        "1 and 2 missed periods: the last command holds"
    );
    assert!(!have[13], "3 missed periods: no command, controlled stop");
    // Tick 14's counters jumped by 4 > ECU_MAX_COUNTER_DELTA: rejected, the ECU re-synchronises
    // on them, and tick 15 is a command again.
    assert!(!have[14]);
    assert!(have[15..].iter().all(|h| *h));
    assert_eq!(ecu.timeouts(), 1);
    assert_eq!(ecu.errors().get(DecodeErrorKind::CounterJump), 3);

    let (have, ecu) = run(30, |k| !(11..=12).contains(&k));
    assert!(have[..11].iter().all(|h| *h));
    assert!(
        have[11..].iter().all(|h| *h),
        "two missed periods: never without a command"
    );
    assert_eq!(ecu.timeouts(), 0);
    assert_eq!(ecu.lost_frames(), 6, "two ticks of three frames");
    assert_eq!(ecu.errors().total(), 0);
    // Nothing before the first command.
    let mut ecu = Ecu::new(P);
    assert!(ecu.command(0).is_none());
}

#[test]
fn a_corrupted_checksum_is_rejected_and_counted() {
    let mut enc = CommandEncoder::new();
    let mut ecu = Ecu::new(P);
    for k in 0..5 {
        for f in &frames(&mut enc, k) {
            ecu.on_frame(k * P, f).unwrap();
        }
    }
    let good = ecu.command(4 * P).unwrap();
    // Tick 5: XBR arrives with one flipped data bit, the others intact.
    let mut f = frames(&mut enc, 5);
    f[0].data[1] ^= 0x04;
    assert!(ecu.on_frame(5 * P, &f[0]).is_err());
    for fr in &f[1..] {
        ecu.on_frame(5 * P, fr).unwrap();
    }
    assert_eq!(ecu.errors().get(DecodeErrorKind::BadChecksum), 1);
    assert_eq!(ecu.errors().total(), 1);
    // The corrupted tick is not applied: the ECU still holds tick 4's command.
    assert_eq!(ecu.command(5 * P), Some(good));
    assert_eq!(ecu.commands_received(), 5);
    assert_eq!(ecu.lost_frames(), 0);
    // A corrupted CRC on VREF_CMD too.
    let mut f = frames(&mut enc, 6);
    f[1].data[0] ^= 0x80;
    assert!(ecu.on_frame(6 * P, &f[1]).is_err());
    assert_eq!(ecu.errors().get(DecodeErrorKind::BadChecksum), 2);
    for fr in [&f[0], &f[2]] {
        ecu.on_frame(6 * P, fr).unwrap();
    }
    // Tick 7 complete again; its XBR follows tick 6's (in sequence), its VREF_CMD follows
    // tick 5's (one frame lost, tolerated).
    let f = frames(&mut enc, 7);
    let mut done = None;
    for fr in &f {
        done = ecu.on_frame(7 * P, fr).unwrap().command;
    }
    assert!(done.is_some());
    assert_eq!(ecu.command(7 * P), done);
    assert_eq!(ecu.lost_frames(), 2, "tick 5's XBR and tick 6's VREF_CMD");
    assert_eq!(ecu.errors().total(), 2);
    assert_eq!(ecu.frames_received(), 5 * 3 + 3 + 3 + 3);
}
