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

use ipc_types::alloc_count::{counted, uncounted, CountingAlloc};
use ipc_types::bus::{Bus, Topic};
use ipc_types::{Actuation, ControllerState};

#[global_allocator]
static A: CountingAlloc = CountingAlloc;

/// The two tests run one after the other: a node of one test going away (e.g. on a failure)
/// would otherwise show up in the other's counts.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn one_allocation_per_sent_sample_none_per_received() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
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
            uncounted(|| {
                assert!(act_in.recv_into(&mut a).expect("recv"));
                assert!(st_in.recv_into(&mut s).expect("recv"));
            });
        }
    });
    assert_eq!(sends, 2 * N, "one allocation per loaned sample");

    let mut got = 0u64;
    let receives = counted(|| {
        for _ in 0..N {
            uncounted(|| {
                act_out.send(&a).expect("send");
                st_out.send(&s).expect("send");
            });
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

/// A port that meets a new peer allocates for the connection on its next send or receive;
/// `Outbox::connect` and `Inbox::wait_for_publishers` move that into init, which is why the
/// controller calls them before its first tick (its plan-request publisher first sends about
/// 1 s into a run, and the planner creates its path publisher after the controller starts).
/// A port connects to the peers that exist when it is created, so each case below creates the
/// port before its peer.
#[test]
fn connecting_in_init_leaves_one_allocation_per_first_send_and_none_per_first_receive() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run = format!("busconn{}", std::process::id());
    let bus = Bus::new(&run, "alloc-test").expect("iceoryx2 node");
    let wait = std::time::Duration::from_secs(5);
    let mut a = Actuation::default();
    let mut s = ControllerState::default();

    // Publisher before subscriber: the publisher's first send connects, and allocates...
    let lazy_out = bus
        .publisher::<Actuation>(Topic::Actuation)
        .expect("publisher");
    let _lazy_in = bus
        .subscriber::<Actuation>(Topic::Actuation)
        .expect("subscriber");
    let n = counted(|| lazy_out.send(&a).expect("send"));
    assert!(n > 1, "the lazy connection allocates ({n})");
    // ...unless it connected first: then the send costs its loan only.
    let out = bus
        .publisher::<ControllerState>(Topic::ControllerState)
        .expect("publisher");
    let st_in = bus
        .subscriber::<ControllerState>(Topic::ControllerState)
        .expect("subscriber");
    out.connect().expect("connect");
    assert_eq!(counted(|| out.send(&s).expect("send")), 1, "the loan only");
    assert!(st_in.recv_into(&mut s).expect("recv"));

    // Subscriber before publisher: its first receive connects, and allocates...
    let run2 = format!("busconn2{}", std::process::id());
    let bus2 = Bus::new(&run2, "alloc-test").expect("iceoryx2 node");
    let lazy_in = bus2
        .subscriber::<Actuation>(Topic::Actuation)
        .expect("subscriber");
    let _lazy_out = bus2
        .publisher::<Actuation>(Topic::Actuation)
        .expect("publisher");
    let n = counted(|| assert!(!lazy_in.recv_into(&mut a).expect("recv")));
    assert!(n > 0, "the lazy connection allocates ({n})");
    // ...unless it waited for the publisher first: then receiving costs nothing.
    let st_in = bus2
        .subscriber::<ControllerState>(Topic::ControllerState)
        .expect("subscriber");
    let out = bus2
        .publisher::<ControllerState>(Topic::ControllerState)
        .expect("publisher");
    st_in.wait_for_publishers(1, wait).expect("publisher");
    out.send(&s).expect("send");
    assert_eq!(
        counted(|| assert!(st_in.recv_into(&mut s).expect("recv"))),
        0,
        "connected in init"
    );
}
