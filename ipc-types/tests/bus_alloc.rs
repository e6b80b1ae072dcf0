//! What the iceoryx2 transport allocates per message after warm-up, counted under a counting
//! global allocator: nothing. The controller's `allocations_after_init` in report.json is 0;
//! this test pins that figure to the publish/subscribe path itself (loan, send, notify, receive,
//! and the wait on a listener), so a change in iceoryx2 (or in [`Outbox::send`]) shows up here
//! rather than as an unexplained count.
//!
//! Why it is 0 (iceoryx2 0.10): `Publisher::loan_uninit` builds a `SampleMutUninit`, whose
//! `ChunkMutSharedState::new` wraps the chunk's bookkeeping in the service's
//! `ArcThreadSafetyPolicy`; for `ipc::Service` that is `SingleThreaded`, an `Rc::new` of 48
//! bytes per loan. The bus uses `pool_service::Service`, whose policy takes a block of a fixed
//! static pool instead: one pool take per loan, counted here separately, and no heap.

use ipc_types::alloc_count::{counted, CountingAlloc};
use ipc_types::bus::{Bus, Topic};
use ipc_types::pool_service;
use ipc_types::{Actuation, ControllerState, ControllerTiming};
use std::time::Duration;

#[global_allocator]
static A: CountingAlloc = CountingAlloc;

/// The two tests run one after the other: a node of one test going away (e.g. on a failure)
/// would otherwise show up in the other's counts.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// 10 000 controller ticks' worth of traffic: three samples sent per tick (actuation, which
/// wakes its listener, state and timing), each received, one of them through the listener
/// wait of `recv_timeout`.
#[test]
fn ten_thousand_ticks_of_publish_subscribe_allocate_nothing() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    const N: u64 = 10_000;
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
    let tm_out = bus
        .publisher::<ControllerTiming>(Topic::ControllerTiming)
        .expect("publisher");
    let tm_in = bus
        .subscriber::<ControllerTiming>(Topic::ControllerTiming)
        .expect("subscriber");
    for o in [act_out.connect(), st_out.connect(), tm_out.connect()] {
        o.expect("connect");
    }
    let mut a = Actuation::default();
    let mut s = ControllerState::default();
    let mut t = ControllerTiming::default();
    // Warm-up: the subscribers connect on their first receive.
    for _ in 0..10 {
        act_out.send(&a).expect("send");
        st_out.send(&s).expect("send");
        tm_out.send(&t).expect("send");
        assert!(act_in.recv_into(&mut a).expect("recv"));
        assert!(st_in.recv_into(&mut s).expect("recv"));
        assert!(tm_in.recv_into(&mut t).expect("recv"));
    }

    let takes0 = pool_service::stats().takes;
    let mut got = 0u64;
    let n = counted(|| {
        for k in 0..N {
            a.vref_mps = k as f64 * 0.01;
            t.tick = k;
            act_out.send(&a).expect("send");
            st_out.send(&s).expect("send");
            tm_out.send(&t).expect("send");
            got += u64::from(
                act_in
                    .recv_timeout(&mut a, Duration::from_secs(5))
                    .expect("recv"),
            );
            got += u64::from(st_in.recv_into(&mut s).expect("recv"));
            got += u64::from(tm_in.recv_into(&mut t).expect("recv"));
        }
    });
    let takes = pool_service::stats().takes - takes0;
    assert_eq!(got, 3 * N, "every sample arrives");
    assert_eq!(t.tick, N - 1);
    assert_eq!(n, 0, "no heap allocation in {N} ticks");
    assert_eq!(takes, 3 * N, "one pool block per loaned sample");
    let st = pool_service::stats();
    assert_eq!(st.exhausted, 0, "the pool never ran out");
    assert!(st.in_use < pool_service::BLOCKS as u64 / 4, "{st:?}");
}

/// An empty topic with a listener: `recv_timeout` sleeps on it and returns false at the
/// timeout, allocating nothing (the planner's idle wait).
#[test]
fn waiting_on_an_empty_topic_allocates_nothing() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run = format!("buswait{}", std::process::id());
    let bus = Bus::new(&run, "alloc-test").expect("iceoryx2 node");
    let _out = bus
        .publisher::<Actuation>(Topic::Actuation)
        .expect("publisher");
    let inbox = bus
        .subscriber::<Actuation>(Topic::Actuation)
        .expect("subscriber");
    inbox
        .wait_for_publishers(1, Duration::from_secs(5))
        .expect("publisher");
    let mut a = Actuation::default();
    let mut got = true;
    let n = counted(|| {
        for _ in 0..5 {
            got &= inbox
                .recv_timeout(&mut a, Duration::from_millis(5))
                .expect("recv");
        }
    });
    assert!(!got, "nothing was sent");
    assert_eq!(n, 0);
}

/// A port that meets a new peer allocates for the connection on its next send or receive;
/// `Outbox::connect` and `Inbox::wait_for_publishers` move that into init, which is why the
/// controller calls them before its first tick (its plan-request publisher first sends about
/// 1 s into a run, and the planner creates its path publisher after the controller starts).
/// A port connects to the peers that exist when it is created, so each case below creates the
/// port before its peer.
#[test]
fn connecting_in_init_leaves_no_allocation_on_the_first_send_or_receive() {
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
    assert_eq!(
        counted(|| out.send(&s).expect("send")),
        0,
        "the loan is a pool take"
    );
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

/// The liveness check of a lockstep wait that ran past its first slice (plant-sim waiting for a
/// slow plan under load): after the publishers were listed once in init
/// (`wait_for_publishers`), checking them again allocates nothing while the same publishers
/// are there. Before, every check listed them (about 5 allocations), and a loaded machine's
/// `no_path` run reported plant-sim allocations after init now and then.
#[test]
fn the_liveness_check_of_a_wait_allocates_nothing_after_init() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run = format!("busalive{}", std::process::id());
    let bus = Bus::new(&run, "alive-test").expect("iceoryx2 node");
    let act_out = bus
        .publisher::<Actuation>(Topic::Actuation)
        .expect("publisher");
    let act_in = bus
        .subscriber::<Actuation>(Topic::Actuation)
        .expect("subscriber");
    act_in
        .wait_for_publishers(1, Duration::from_secs(5))
        .expect("publisher");
    let mut live = 0;
    let n = counted(|| {
        for _ in 0..1_000 {
            live += act_in.live_publishers();
        }
    });
    assert_eq!(live, 1_000, "the publisher of this process counts as alive");
    assert_eq!(n, 0, "{n} allocations in 1 000 liveness checks");
    // A publisher that goes away is noticed (by a new listing).
    drop(act_out);
    assert_eq!(act_in.live_publishers(), 0);
}
