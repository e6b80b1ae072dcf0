//! The candump log: what `CanOutput` / `CanLogWriter` write parses back through the `socketcan`
//! crate's candump reader into exactly the frames and commands sent, in order, none missing
//! (issue 6, acceptance).

use ipc_types::can::{quantised_command, CanFrame, FRAMES_PER_COMMAND};
use ipc_types::{Actuation, ActuationMode};
use plant_sim::can_io::{
    parse_candump_commands, parse_candump_file, CanLogError, CanLogWriter, CanOutput,
    DEFAULT_CAN_IFACE,
};
use std::path::PathBuf;

fn tmp(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("can_log");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A closed-loop-like command sequence: accelerate, steer, brake, NaN glitch, out of range.
fn command(k: u64) -> Actuation {
    let t = k as f64 * 0.02;
    Actuation {
        tick: k,
        vref_mps: match k {
            1234 => f64::NAN,
            2000 => 80.0, // above the VREF range: clamped
            _ => (t * 0.5).min(22.22) - 2.78,
        },
        brake_demand_mps2: if k % 300 < 50 {
            (k % 300) as f64 * 0.13
        } else {
            0.0
        },
        curvature_demand_1pm: 0.3 * (t * 0.7).sin(),
        mode: [ActuationMode::Normal, ActuationMode::Fallback][(k % 2) as usize],
        ..Actuation::default()
    }
}

const PERIOD_NS: u64 = 20_000_000;

#[test]
fn a_written_log_parses_back_into_exactly_the_commands_sent() {
    let path = tmp("closed_loop.log");
    let n = 3_000u64;
    let mut sent_frames: Vec<(u64, CanFrame)> = Vec::new();
    {
        let mut out = CanOutput::new(None, Some(&path)).unwrap();
        assert!(!out.has_socket());
        for k in 0..n {
            let (frames, _) = out.send(k * PERIOD_NS, &command(k)).unwrap();
            sent_frames.extend(frames.iter().map(|f| (k * PERIOD_NS, *f)));
        }
        let s = out.stats();
        assert_eq!((s.commands, s.frames), (n, n * FRAMES_PER_COMMAND as u64));
        assert_eq!(s.non_finite, 1);
        assert_eq!(s.clamped, 1);
    }
    let frames = parse_candump_file(&path).unwrap();
    assert_eq!(frames.len(), sent_frames.len());
    for (got, (t, f)) in frames.iter().zip(&sent_frames) {
        assert_eq!(
            (got.t_ns, &got.iface[..], got.frame),
            (*t, DEFAULT_CAN_IFACE, *f)
        );
    }
    let cmds = parse_candump_commands(&path).unwrap();
    assert_eq!(cmds.len() as u64, n, "one command per tick, none missing");
    for (k, c) in cmds.iter().enumerate() {
        let k = k as u64;
        assert_eq!(c.t_ns, k * PERIOD_NS, "in order");
        let want = quantised_command(&command(k), (k % 16) as u8);
        assert_eq!(c.command, want, "tick {k}");
    }
}

#[test]
fn each_tick_is_on_disk_before_the_next_one_is_written() {
    let path = tmp("flush.log");
    let mut w = CanLogWriter::create(&path, "vcan0").unwrap();
    let mut out = CanOutput::new(None, None).unwrap();
    for k in 0..5u64 {
        let (frames, _) = out.send(k * PERIOD_NS, &command(k)).unwrap();
        w.write_frames(k * PERIOD_NS, &frames).unwrap();
        // Read while the writer is still open, as after a crash.
        let on_disk = parse_candump_file(&path).unwrap();
        assert_eq!(on_disk.len() as u64, (k + 1) * FRAMES_PER_COMMAND as u64);
    }
    assert_eq!(w.frames(), 15);
}

#[test]
fn a_missing_or_truncated_frame_is_reported() {
    let path = tmp("gap.log");
    {
        let mut out = CanOutput::new(None, Some(&path)).unwrap();
        for k in 0..20 {
            out.send(k * PERIOD_NS, &command(k)).unwrap();
        }
    }
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = text.lines().collect();

    let gap = tmp("gap_missing.log");
    let mut kept: Vec<&str> = lines.clone();
    kept.remove(31); // tick 10's VREF_CMD
    std::fs::write(&gap, kept.join("\n") + "\n").unwrap();
    match parse_candump_commands(&gap) {
        // Tick 10's CURV_CMD and tick 11's XBR still pass; tick 11's VREF_CMD is the jump.
        Err(CanLogError::Decode { line: 34, .. }) => {}
        other => panic!("expected a counter jump at line 34, got {other:?}"),
    }

    let cut = tmp("gap_cut.log");
    std::fs::write(&cut, lines[..lines.len() - 1].join("\n") + "\n").unwrap();
    assert!(matches!(
        parse_candump_commands(&cut),
        Err(CanLogError::IncompleteTail { frames: 2 })
    ));
}
