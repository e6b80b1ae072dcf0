//! The CAN codec allocates nothing: encoding, decoding and candump formatting / parsing of
//! warm ticks under a counting global allocator (STYLE.md, "Prove it"). Only allocations of
//! the test's own thread count (the test harness's threads allocate on their own schedule).

use ipc_types::alloc_count::{counted, CountingAlloc};
use ipc_types::can::*;
use ipc_types::{Actuation, ActuationMode};

#[global_allocator]
static A: CountingAlloc = CountingAlloc;

fn tick(
    k: u64,
    enc: &mut CommandEncoder,
    dec: &mut CommandDecoder,
    line: &mut CandumpLine,
) -> (usize, u64) {
    let a = Actuation {
        vref_mps: (k % 2000) as f64 * 0.01 - 2.0,
        brake_demand_mps2: (k % 7) as f64 * 0.9,
        curvature_demand_1pm: if k.is_multiple_of(97) {
            f64::NAN
        } else {
            (k % 35) as f64 * 0.01 - 0.17
        },
        mode: ActuationMode::Normal,
        ..Actuation::default()
    };
    let mut frames = [CanFrame::default(); FRAMES_PER_COMMAND];
    enc.encode(&a, &mut frames);
    let mut complete = 0;
    let mut bytes = 0u64;
    for f in &frames {
        line.format(k * 20_000_000, "vcan0", f).unwrap();
        let r = parse_candump_line(line.as_str()).unwrap();
        bytes += line.as_str().len() as u64;
        if dec.decode(&r.frame).unwrap().command.is_some() {
            complete += 1;
        }
    }
    // Errors take the same allocation-free path.
    let mut bad = frames[0];
    bad.data[0] ^= 1;
    let _ = dec.decode(&bad);
    (complete, bytes)
}

#[test]
fn codec_allocates_nothing_after_construction() {
    let mut enc = CommandEncoder::new();
    let mut dec = CommandDecoder::new();
    let mut line = CandumpLine::new();
    for k in 0..10 {
        tick(k, &mut enc, &mut dec, &mut line);
    }
    let mut complete = 0;
    let mut bytes = 0;
    let n = counted(|| {
        for k in 10..20_010 {
            let (c, b) = tick(k, &mut enc, &mut dec, &mut line);
            complete += c;
            bytes += b;
        }
    });
    assert_eq!(n, 0, "allocations in 20 000 ticks");
    assert_eq!(complete, 20_000);
    assert!(bytes > 0);
}
