//! The ECU receiver allocates nothing per frame or per query (counting global allocator,
//! counting only this test's thread).

use ipc_types::alloc_count::{counted, CountingAlloc};
use ipc_types::can::{CanFrame, CommandEncoder, FRAMES_PER_COMMAND};
use ipc_types::{Actuation, ActuationMode};
use plant_sim::ecu::Ecu;

#[global_allocator]
static A: CountingAlloc = CountingAlloc;

#[test]
fn ecu_allocates_nothing_after_construction() {
    const P: u64 = 20_000_000;
    let mut enc = CommandEncoder::new();
    let mut ecu = Ecu::new(P);
    let mut frames = [CanFrame::default(); FRAMES_PER_COMMAND];
    let mut some = 0u64;
    let n = counted(|| {
        for k in 0..20_000u64 {
            let a = Actuation {
                vref_mps: (k % 100) as f64 * 0.1,
                mode: ActuationMode::Normal,
                ..Actuation::default()
            };
            enc.encode(&a, &mut frames);
            // Drop a burst now and then, corrupt a frame now and then.
            if k % 500 < 490 {
                for (i, f) in frames.iter().enumerate() {
                    let mut f = *f;
                    if k.is_multiple_of(97) && i == 1 {
                        f.data[0] ^= 1;
                    }
                    let _ = ecu.on_frame(k * P, &f);
                }
            }
            some += ecu.command(k * P).is_some() as u64;
        }
    });
    assert_eq!(n, 0, "allocations in 20 000 ticks");
    assert!(some > 18_000 && ecu.timeouts() == 40 && ecu.errors().total() > 0);
}
