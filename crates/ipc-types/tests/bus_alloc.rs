//! What the iceoryx2 transport allocates per message after warm-up, counted under a counting
//! global allocator. The controller's `allocations_after_init` in report.json is exactly one
//! allocation per published sample; this test pins that figure to its cause, so a change in
//! iceoryx2 (or in [`Outbox::send`]) shows up here rather than as an unexplained count.
//!
//! The cause (iceoryx2 0.10): `Publisher::loan_uninit` builds a `SampleMutUninit`, whose
//! `ChunkMutSharedState::new` wraps the chunk's bookkeeping in the service's
//! `ArcThreadSafetyPolicy`; for `ipc::Service` that is `SingleThreaded`, an `Rc::new` of 48
//! bytes, freed when the sample is sent. Receiving allocates nothing. The policy is an
//! associated type of the sealed `Service` trait, so it cannot be replaced from outside the
//! crate; publish-subscribe has no loan that avoids it.

use ipc_types::bus::{Bus, Topic};
use ipc_types::{Actuation, ControllerState};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;
static ALLOCS: AtomicU64 = AtomicU64::new(0);
thread_local! {
    static COUNT_HERE: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if COUNT_HERE.with(|c| c.get()) {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: `p` came from `System.alloc` with the same layout.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count();
        // SAFETY: as above.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static A: Counting = Counting;

/// Allocations of this thread while `f` runs.
fn counted(f: impl FnOnce()) -> u64 {
    let before = ALLOCS.load(Ordering::SeqCst);
    COUNT_HERE.with(|c| c.set(true));
    f();
    COUNT_HERE.with(|c| c.set(false));
    ALLOCS.load(Ordering::SeqCst) - before
}

#[test]
fn one_allocation_per_sent_sample_none_per_received() {
    const N: u64 = 2000;
    let run = format!("busalloc{}", std::process::id());
    let bus = Bus::new(&run, "alloc-test").expect("iceoryx2 node");
    let act_out = bus
        .publisher::<Actuation>(Topic::Actuation)
        .expect("publisher");
    let act_in = bus
        .subscriber::<Actuation>(Topic::Actuation)
        .expect("subscriber");
    let st_out = bus
        .publisher::<ControllerState>(Topic::ControllerState)
        .expect("publisher");
    let st_in = bus
        .subscriber::<ControllerState>(Topic::ControllerState)
        .expect("subscriber");
    let mut a = Actuation::default();
    let mut s = ControllerState::default();
    // Warm-up: connections are set up on the first sends.
    for _ in 0..10 {
        act_out.send(&a).expect("send");
        st_out.send(&s).expect("send");
        assert!(act_in.recv_into(&mut a).expect("recv"));
        assert!(st_in.recv_into(&mut s).expect("recv"));
    }

    let sends = counted(|| {
        for k in 0..N {
            a.vref_mps = k as f64 * 0.01;
            act_out.send(&a).expect("send");
            st_out.send(&s).expect("send");
            // Keep the queues short; receiving is counted separately below.
            COUNT_HERE.with(|c| c.set(false));
            assert!(act_in.recv_into(&mut a).expect("recv"));
            assert!(st_in.recv_into(&mut s).expect("recv"));
            COUNT_HERE.with(|c| c.set(true));
        }
    });
    assert_eq!(sends, 2 * N, "one allocation per loaned sample");

    let mut got = 0u64;
    let receives = counted(|| {
        for _ in 0..N {
            COUNT_HERE.with(|c| c.set(false));
            act_out.send(&a).expect("send");
            st_out.send(&s).expect("send");
            COUNT_HERE.with(|c| c.set(true));
            got += u64::from(act_in.recv_into(&mut a).expect("recv"));
            got += u64::from(st_in.recv_into(&mut s).expect("recv"));
        }
    });
    assert_eq!(got, 2 * N, "every sample arrives");
    assert_eq!(
        receives, 0,
        "receiving copies out of shared memory without allocating"
    );
}
