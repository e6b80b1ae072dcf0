//! The CAN stage of a tick: encoding one command into its three J1939 frames (XBR, VREF_CMD,
//! CURV_CMD: quantisation, counters, checksums), formatting them as candump log lines (what
//! `truck-sim` writes to `can.log`), and decoding them back (the ECU side of `--actuation can`:
//! identifier, length, counter and checksum checks, reassembly of the command). The SocketCAN
//! write itself is not timed here: this kernel has no CAN support.
//!
//! `cargo bench -p benches --bench can`

use criterion::{criterion_group, criterion_main, Criterion};
use ipc_types::can::{CanFrame, CandumpLine, CommandDecoder, CommandEncoder, FRAMES_PER_COMMAND};
use ipc_types::{Actuation, ActuationMode};
use std::hint::black_box;

/// A varying command (so that no branch is always the same): tick `k` of a slow oscillation
/// between driving and braking.
fn command(k: u64) -> Actuation {
    let s = (k as f64 * 0.01).sin();
    Actuation {
        vref_mps: 6.0 + 4.0 * s,
        brake_demand_mps2: if s < -0.5 { -3.0 * s } else { 0.0 },
        curvature_demand_1pm: 0.1 * (k as f64 * 0.003).cos(),
        mode: ActuationMode::Normal,
        ..Default::default()
    }
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("can");
    let mut enc = CommandEncoder::new();
    let mut frames = [CanFrame::default(); FRAMES_PER_COMMAND];
    let mut k = 0u64;
    g.bench_function("encode_command", |b| {
        b.iter(|| {
            k += 1;
            black_box(enc.encode(black_box(&command(k)), &mut frames));
        })
    });

    let mut line = CandumpLine::new();
    g.bench_function("candump_three_lines", |b| {
        b.iter(|| {
            for f in &frames {
                line.format(black_box(1_234_567_890_123), "vcan0", f)
                    .unwrap();
                black_box(line.as_str().len());
            }
        })
    });

    // Decoding needs frames in counter sequence: encode a fresh set each iteration and decode
    // it (the encode is measured above and can be subtracted).
    let mut enc = CommandEncoder::new();
    let mut dec = CommandDecoder::new();
    let mut k = 0u64;
    g.bench_function("encode_and_decode_command", |b| {
        b.iter(|| {
            k += 1;
            enc.encode(&command(k), &mut frames);
            for f in &frames {
                let d = dec.decode(black_box(f)).expect("own frames decode");
                black_box(d);
            }
        })
    });
    g.finish();
    assert_eq!(
        dec.errors().total(),
        0,
        "the decoder rejected frames of its own encoder"
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
