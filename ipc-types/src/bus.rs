//! The iceoryx2 transport: one node per process, one publish-subscribe service per topic.
//!
//! Service names are `truck/<run id>/<topic>`, so two runs never share a service, and every
//! process removes the stale resources of dead nodes (a crashed earlier run) before it creates
//! its own. Services are created with `enable_safe_overflow(false)` and publishers with
//! [`BackpressureStrategy::RetryUntilDelivered`]: in lockstep a slow subscriber (the recorder)
//! holds the publisher back instead of losing a message.
//!
//! The service type is [`crate::pool_service::Service`] (`ipc::Service` with a fixed pool behind
//! its per-sample shared state), so sending and receiving allocate nothing once connected.
//!
//! Topics on which a process blocks ([`Topic::wakes`]) also have an event service: the
//! publisher notifies after each send and a subscriber waits on its listener
//! ([`Inbox::recv_timeout`]), so a process that waits for a message sleeps in the kernel instead
//! of polling.

use crate::pool_service::Service as S;
use core::time::Duration;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::cell::Cell;
use std::time::Instant;

/// The topics of the system.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    /// [`crate::SensorFrame`], plant → controller.
    Sensors,
    /// [`crate::Actuation`], controller → plant and CAN side.
    Actuation,
    /// [`crate::PlanRequest`], controller → planner.
    PlanRequest,
    /// [`crate::PathMsg`], planner → controller.
    Path,
    /// [`crate::ControllerState`], controller → evaluation.
    ControllerState,
    /// [`crate::Truth`], plant → evaluation only.
    Truth,
    /// [`crate::ControllerTiming`], controller → evaluation (wall clock).
    ControllerTiming,
    /// [`crate::PlannerTiming`], planner → evaluation (wall clock).
    PlannerTiming,
    /// Raw CAN frames: the virtual bus where SocketCAN is absent.
    CanBus,
    /// [`crate::PlantTiming`], plant-sim → evaluation (wall clock).
    PlantTiming,
}

impl Topic {
    /// The topic's last name component.
    pub const fn name(self) -> &'static str {
        match self {
            Topic::Sensors => "sensors",
            Topic::Actuation => "actuation",
            Topic::PlanRequest => "plan_request",
            Topic::Path => "path",
            Topic::ControllerState => "controller_state",
            Topic::Truth => "truth",
            Topic::ControllerTiming => "controller_timing",
            Topic::PlannerTiming => "planner_timing",
            Topic::CanBus => "can_bus",
            Topic::PlantTiming => "plant_timing",
        }
    }

    /// True for the topics a process blocks on (the controller on sensors and paths, the plant
    /// on actuation and the CAN bus, the planner on requests): their publishers notify after
    /// every send. The diagnostics topics are read only by the recorder, which polls.
    pub const fn wakes(self) -> bool {
        matches!(
            self,
            Topic::Sensors | Topic::Actuation | Topic::PlanRequest | Topic::Path | Topic::CanBus
        )
    }
}

impl Topic {
    /// Queue depth of the topic's subscribers: deep enough that nothing is dropped in lockstep
    /// and that the recorder's back-pressure never closes a cycle with the plant (the CAN
    /// virtual bus carries three frames per tick). Plan requests and paths are rare and large.
    pub const fn queue_depth(self) -> usize {
        match self {
            Topic::PlanRequest | Topic::Path => 16,
            _ => 1024,
        }
    }
}

/// A failure of the transport, with what was being done.
#[derive(Debug)]
pub struct BusError(pub String);

impl core::fmt::Display for BusError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "iceoryx2: {}", self.0)
    }
}

impl std::error::Error for BusError {}

fn err(what: &str, e: impl core::fmt::Debug) -> BusError {
    BusError(format!("{what}: {e:?}"))
}

/// A publisher of `T` on one topic.
pub type Pub<T> = Publisher<S, T, ()>;
/// A subscriber of `T` on one topic.
pub type Sub<T> = Subscriber<S, T, ()>;
type PubSubFactory<T> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, T, ()>;
type EventFactory = iceoryx2::service::port_factory::event::PortFactory<S>;

/// A process's connection to the system.
pub struct Bus {
    node: Node<S>,
    run_id: String,
}

impl core::fmt::Debug for Bus {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Bus").field("run_id", &self.run_id).finish()
    }
}

/// Removes the resources of dead iceoryx2 nodes (a crashed process of an earlier run) and
/// returns how many nodes it cleaned.
pub fn cleanup_dead_nodes() -> usize {
    let mut cleaned = 0;
    let _ = Node::<S>::list(Config::global_config(), |state| {
        if let NodeState::<S>::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    cleaned
}

impl Bus {
    /// Joins run `run_id` as process `process` (letters, digits, '-', '_').
    pub fn new(run_id: &str, process: &str) -> Result<Self, BusError> {
        set_log_level(LogLevel::Error);
        cleanup_dead_nodes();
        let name: NodeName = format!("{process}-{run_id}")
            .as_str()
            .try_into()
            .map_err(|e| err("node name", e))?;
        let node = NodeBuilder::new()
            .name(&name)
            // Our processes handle their own signals: the launcher forwards termination.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<S>()
            .map_err(|e| err("create node", e))?;
        Ok(Self {
            node,
            run_id: run_id.to_string(),
        })
    }

    /// The run this bus belongs to.
    pub fn run_id(&self) -> &str {
        &self.run_id
    }

    fn service<T: core::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        topic: Topic,
    ) -> Result<PubSubFactory<T>, BusError> {
        let name: ServiceName = format!("truck/{}/{}", self.run_id, topic.name())
            .as_str()
            .try_into()
            .map_err(|e| err("service name", e))?;
        self.node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .enable_safe_overflow(false)
            .subscriber_max_buffer_size(topic.queue_depth())
            .history_size(0)
            .max_publishers(4)
            .max_subscribers(4)
            .max_nodes(16)
            .open_or_create()
            .map_err(|e| err(&format!("open service {}", topic.name()), e))
    }

    /// The event service beside `topic` (only for [`Topic::wakes`]).
    fn wake_service(&self, topic: Topic) -> Result<Option<EventFactory>, BusError> {
        if !topic.wakes() {
            return Ok(None);
        }
        let name: ServiceName = format!("truck/{}/{}/wake", self.run_id, topic.name())
            .as_str()
            .try_into()
            .map_err(|e| err("service name", e))?;
        self.node
            .service_builder(&name)
            .event()
            .max_notifiers(4)
            .max_listeners(8)
            .max_nodes(16)
            .open_or_create()
            .map(Some)
            .map_err(|e| err(&format!("open event service {}", topic.name()), e))
    }

    /// A publisher on `topic`, and a handle that reports its subscriber count.
    pub fn publisher<T: core::fmt::Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: Topic,
    ) -> Result<Outbox<T>, BusError> {
        let service = self.service::<T>(topic)?;
        let publisher = service
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .max_loaned_samples(2)
            .create()
            .map_err(|e| err(&format!("publisher {}", topic.name()), e))?;
        let notifier = match self.wake_service(topic)? {
            Some(ev) => Some(
                ev.notifier_builder()
                    .create()
                    .map_err(|e| err(&format!("notifier {}", topic.name()), e))?,
            ),
            None => None,
        };
        Ok(Outbox {
            publisher,
            notifier,
            service,
            topic,
        })
    }

    /// A subscriber on `topic`.
    pub fn subscriber<T: core::fmt::Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: Topic,
    ) -> Result<Inbox<T>, BusError> {
        let service = self.service::<T>(topic)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(topic.queue_depth())
            .create()
            .map_err(|e| err(&format!("subscriber {}", topic.name()), e))?;
        let listener = match self.wake_service(topic)? {
            Some(ev) => Some(
                ev.listener_builder()
                    .create()
                    .map_err(|e| err(&format!("listener {}", topic.name()), e))?,
            ),
            None => None,
        };
        Ok(Inbox {
            subscriber,
            listener,
            service,
            topic,
            known_pids: Cell::new([0; MAX_KNOWN_PUBLISHERS]),
            known_len: Cell::new(0),
            spin: Cell::new(Duration::ZERO),
        })
    }
}

/// Polls `count` every 2 ms until it reaches `n` (start-up only); an error naming the `port` kind and the
/// topic after `timeout`.
fn wait_for_count(
    topic: Topic,
    port: &str,
    n: usize,
    timeout: Duration,
    count: impl Fn() -> usize,
) -> Result<(), BusError> {
    let t0 = Instant::now();
    while count() < n {
        if t0.elapsed() > timeout {
            return Err(BusError(format!(
                "no {port} on {} after {timeout:?} (have {}, need {n})",
                topic.name(),
                count()
            )));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}

/// A publisher and its service (and, on a [`Topic::wakes`] topic, its notifier).
pub struct Outbox<T: core::fmt::Debug + ZeroCopySend + Copy + 'static> {
    publisher: Pub<T>,
    notifier: Option<Notifier<S>>,
    service: PubSubFactory<T>,
    topic: Topic,
}

impl<T: core::fmt::Debug + ZeroCopySend + Copy + 'static> Outbox<T> {
    /// Copies `msg` into a shared-memory sample, delivers it to every subscriber and wakes the
    /// ones that wait.
    pub fn send(&self, msg: &T) -> Result<(), SendFailed> {
        let sample = self.publisher.loan_uninit().map_err(|_| SendFailed)?;
        let sample = sample.write_payload(*msg);
        sample.send().map_err(|_| SendFailed)?;
        if let Some(n) = &self.notifier {
            // A lost wake-up only delays a waiter to its timeout; the sample is delivered.
            let _ = n.notify();
        }
        Ok(())
    }

    /// Connects to every subscriber (and listener) there is now. iceoryx2 otherwise does it
    /// (and allocates for it) on the first send after a subscriber appears, which for a
    /// publisher that sends rarely falls long after init.
    pub fn connect(&self) -> Result<(), BusError> {
        self.publisher
            .update_connections()
            .map_err(|e| err(&format!("connect {}", self.topic.name()), e))?;
        if let Some(n) = &self.notifier {
            n.update_connections()
                .map_err(|e| err(&format!("connect notifier {}", self.topic.name()), e))?;
        }
        Ok(())
    }

    /// Subscribers connected now.
    pub fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Waits until at least `n` subscribers are connected, or `timeout` passes.
    pub fn wait_for_subscribers(&self, n: usize, timeout: Duration) -> Result<(), BusError> {
        wait_for_count(self.topic, "subscriber", n, timeout, || self.subscribers())
    }
}

/// A send failed (the service is gone or full beyond recovery).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SendFailed;

/// A subscriber and its service (and, on a [`Topic::wakes`] topic, its listener).
pub struct Inbox<T: core::fmt::Debug + ZeroCopySend + Copy + 'static> {
    subscriber: Sub<T>,
    listener: Option<Listener<S>>,
    service: PubSubFactory<T>,
    topic: Topic,
    /// Process ids of the publishers seen by the last listing ([`Inbox::live_publishers`]),
    /// so that the next liveness check can look at them without listing (which allocates).
    known_pids: Cell<[i32; MAX_KNOWN_PUBLISHERS]>,
    known_len: Cell<usize>,
    /// How long [`Inbox::recv_timeout`] polls before it sleeps ([`Inbox::set_spin`]).
    spin: Cell<Duration>,
}

/// Publishers whose process ids an [`Inbox`] remembers for its allocation-free liveness check.
const MAX_KNOWN_PUBLISHERS: usize = 8;

/// True when process `pid` exists (signal 0 delivers nothing; EPERM: it exists, not ours).
fn process_alive(pid: i32) -> bool {
    // SAFETY: signal 0 delivers nothing; it only checks that the process exists.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

impl<T: core::fmt::Debug + ZeroCopySend + Copy + 'static> Inbox<T> {
    /// The next message, copied out of shared memory, if any.
    pub fn try_recv(&self) -> Result<Option<T>, RecvFailed> {
        match self.subscriber.receive() {
            Ok(Some(s)) => Ok(Some(*s.payload())),
            Ok(None) => Ok(None),
            Err(_) => Err(RecvFailed),
        }
    }

    /// Copies the next message into `out`; true when there was one. Avoids a large copy on the
    /// stack for big messages.
    pub fn recv_into(&self, out: &mut T) -> Result<bool, RecvFailed> {
        match self.subscriber.receive() {
            Ok(Some(s)) => {
                *out = *s.payload();
                Ok(true)
            }
            Ok(None) => Ok(false),
            Err(_) => Err(RecvFailed),
        }
    }

    /// Hands the next message, if any, to `f` where it lies in shared memory (nothing is copied
    /// out) and returns what `f` returns; the sample goes back to its publisher when `f` is done.
    pub fn recv_with<R>(&self, f: impl FnOnce(&T) -> R) -> Result<Option<R>, RecvFailed> {
        match self.subscriber.receive() {
            Ok(Some(s)) => Ok(Some(f(s.payload()))),
            Ok(None) => Ok(None),
            Err(_) => Err(RecvFailed),
        }
    }

    /// Waits for the next message up to `timeout`. On a [`Topic::wakes`] topic the thread
    /// sleeps on the topic's listener until a publisher notifies (each send does, after the
    /// sample is delivered, so a sample never waits for a wake-up that came before it); on the
    /// others it polls every millisecond. Returns early (false) once SIGINT or SIGTERM arrived.
    ///
    /// With a spin set ([`Inbox::set_spin`]) it first polls for up to that long, and sleeps
    /// only if nothing came.
    pub fn recv_timeout(&self, out: &mut T, timeout: Duration) -> Result<bool, RecvFailed> {
        let t0 = Instant::now();
        let spin = self.spin.get().min(timeout);
        if !spin.is_zero() {
            loop {
                if self.recv_into(out)? {
                    return Ok(true);
                }
                if t0.elapsed() >= spin {
                    break;
                }
                core::hint::spin_loop();
            }
        }
        loop {
            if self.recv_into(out)? {
                return Ok(true);
            }
            let elapsed = t0.elapsed();
            if elapsed >= timeout || crate::process::terminate_requested() {
                return Ok(false);
            }
            let left = timeout - elapsed;
            match &self.listener {
                Some(l) => {
                    if l.timed_wait(|_| {}, left).is_err() {
                        // A signal interrupts the wait: SIGINT/SIGTERM end it, others retry.
                        if crate::process::terminate_requested() {
                            return Ok(false);
                        }
                        if self.subscriber.has_samples().is_err() {
                            return Err(RecvFailed);
                        }
                    }
                }
                None => std::thread::sleep(left.min(Duration::from_millis(1))),
            }
        }
    }

    /// Makes [`Inbox::recv_timeout`] poll for up to `spin` before it sleeps on the listener
    /// (0, the default: it sleeps at once). A reply that comes within `spin` is taken without
    /// a wake-up, at the price of a core busy for up to `spin` per wait. No process sets it:
    /// on this 2-core machine under load the `ipc_roundtrip` bench measured the round trip
    /// worse with a 50 µs spin on both sides than sleeping at once (p50 about 130 µs against
    /// 31–34 µs; README, "IPC round trip, issue 21"), since the spinning process holds the
    /// core its woken partner would run on.
    pub fn set_spin(&self, spin: Duration) {
        self.spin.set(spin);
    }

    /// True when a message is waiting (it stays queued).
    pub fn has_pending(&self) -> Result<bool, RecvFailed> {
        self.subscriber.has_samples().map_err(|_| RecvFailed)
    }

    /// Publishers on the topic now.
    pub fn publishers(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    /// Publishers on the topic whose process is still alive. A process that was killed leaves
    /// its publisher registered until someone cleans up its dead node, which lists every node
    /// of the machine (about 13 000 allocations here); this looks only at the service's
    /// publishers and their process ids (signal 0). iceoryx2's listing still allocates (2 allocations
    /// per listing, counted in `bus_alloc.rs`), so the ids it finds are remembered: while the topic has as many
    /// publishers as remembered ids (the usual case: the same processes since start-up), the
    /// check looks at those ids alone and allocates nothing. A lockstep wait that runs past a
    /// second under load (a slow plan) no longer allocates after init; a publisher that came
    /// or went since the last listing makes it list again.
    pub fn live_publishers(&self) -> usize {
        let n = self.known_len.get();
        if n > 0 && n == self.publishers() {
            let pids = self.known_pids.get();
            return pids[..n].iter().filter(|&&p| process_alive(p)).count();
        }
        let mut pids = [0; MAX_KNOWN_PUBLISHERS];
        let mut known = 0;
        let mut all_known = true;
        let mut live = 0;
        self.service.dynamic_config().list_publishers(|d| {
            let alive = match d.node_id.pid::<S>() {
                Ok(pid) => {
                    if known < MAX_KNOWN_PUBLISHERS {
                        pids[known] = pid.value();
                        known += 1;
                    } else {
                        all_known = false;
                    }
                    process_alive(pid.value())
                }
                Err(_) => {
                    all_known = false;
                    true
                }
            };
            live += usize::from(alive);
            CallbackProgression::Continue
        });
        self.known_pids.set(pids);
        self.known_len.set(if all_known { known } else { 0 });
        live
    }

    /// Waits until at least `n` publishers exist on the topic, or `timeout` passes, then polls
    /// once so that the subscriber connects to them now: iceoryx2 sets up a connection (and
    /// allocates for it) on the first receive after a publisher appears, and a process that
    /// counts its allocations after init wants that inside init.
    pub fn wait_for_publishers(&self, n: usize, timeout: Duration) -> Result<(), BusError> {
        wait_for_count(self.topic, "publisher", n, timeout, || self.publishers())?;
        // A sample that is already there stays queued; only the connection is made here.
        let _ = self.subscriber.has_samples();
        // Remember the publishers' process ids now, inside init (the listing allocates).
        let _ = self.live_publishers();
        Ok(())
    }

    /// The topic.
    pub fn topic(&self) -> Topic {
        self.topic
    }
}

/// A receive failed (the service is gone).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecvFailed;
