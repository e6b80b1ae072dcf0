//! One iceoryx2 round trip between two processes: this process publishes an `Actuation` on one
//! service, a child process (this same binary, re-executed) copies it back on another, and the
//! time until it returns is measured. Prints criterion's estimate, then p50 / p99 / max of
//! 20 000 timed round trips of its own (criterion reports means and medians only).
//!
//! Then, in the same run, the variants that show where that time goes (issue 21), each against
//! its own child process, 1 000 round trips of warm-up and 20 000 timed, p50 / p99 / max:
//! - the clock alone (two `Instant::now`, nothing between);
//! - the floor of shared memory between two cores: a counter ping-ponged through one cache line
//!   (and through two, one written by each side, as a queue's head and tail are), both sides
//!   spinning;
//! - the same with a kernel wake-up instead of spinning: a futex on the shared word, and a pair
//!   of pipes;
//! - iceoryx2 through the project's `Bus` on topics without an event service (no notify per
//!   send), with the real messages copied out, with the real messages read in place (by loan),
//!   and with a `u64` both ways;
//! - iceoryx2 with a `u64` on the real (notifying) topics, polled: the cost of the notify;
//! - iceoryx2 as the processes run it: the real topics, each send notifies, and both sides
//!   sleep on their listener (`Inbox::recv_timeout`) until the message is there; the same
//!   after polling for up to 50 µs first (`Inbox::set_spin`); both again with an echo that
//!   works 20 µs (about a plant step) before it replies.
//!
//! Every child dies with this process (`PR_SET_PDEATHSIG`) and also ends on a stop message.
//! For looking at a few iceoryx2 variants alone: `IPC_ONLY=ice-sleep,ice-spin-sleep` (the
//! first measurement always runs), `IPC_SPIN_US=N` (the spin of the spin-then-sleep
//! variants), `IPC_PROFILE_LOCAL=1` (the one-process `u64` loop for 5 s, for `perf record`).
use criterion::Criterion;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use ipc_types::bus::{Bus, Topic};
use ipc_types::{Actuation, SensorFrame};
use std::os::fd::RawFd;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::time::{Duration, Instant};

const RUN_ID: &str = "bench-roundtrip";
const SAMPLES: usize = 20_000;
const WARM_UP: u64 = 1000;
/// The stop message of the floor variants (and the tick that ends an iceoryx2 child).
const STOP: u64 = u64::MAX;
const STOP32: u32 = u32::MAX;

fn echo() {
    let bus = Bus::new(RUN_ID, "echo").unwrap();
    let ping = bus.subscriber::<Actuation>(Topic::Actuation).unwrap();
    let pong = bus.publisher::<SensorFrame>(Topic::Sensors).unwrap();
    let mut reply = SensorFrame::default();
    loop {
        match ping.try_recv() {
            Ok(Some(a)) => {
                if a.tick == u64::MAX {
                    return;
                }
                reply.tick = a.tick;
                pong.send(&reply).unwrap();
            }
            Ok(None) => std::hint::spin_loop(),
            Err(_) => return,
        }
    }
}

/// In a child: ends it when the parent (whose pid is in `IPC_PARENT`) goes away, even while it
/// spins or sleeps.
fn die_with_parent() {
    let parent: i32 = std::env::var("IPC_PARENT")
        .ok()
        .and_then(|p| p.parse().ok())
        .unwrap_or(0);
    // SAFETY: prctl and getppid take no pointers.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
        if libc::getppid() != parent {
            // The parent was gone before the death signal was armed.
            libc::_exit(1);
        }
    }
}

/// Starts this binary as the child of `variant`, with `extra` environment.
fn spawn(variant: &str, extra: &[(&str, String)]) -> Child {
    let mut cmd = Command::new(std::env::current_exe().unwrap());
    cmd.env("IPC_ECHO", variant)
        .env("IPC_PARENT", std::process::id().to_string())
        .stdout(Stdio::null());
    for (k, v) in extra {
        cmd.env(k, v);
    }
    cmd.spawn().expect("start the echo process")
}

/// p50 / p99 / max in µs of `SAMPLES` timed calls of `round_trip(tick)`, after `WARM_UP`
/// untimed ones; ticks start at 1 and never repeat.
fn measure(name: &str, mut round_trip: impl FnMut(u64)) {
    let mut tick = 0u64;
    for _ in 0..WARM_UP {
        tick += 1;
        round_trip(tick);
    }
    let mut samples = timed(&mut tick, &mut round_trip);
    print_percentiles(name, &mut samples, 2);
}

/// `SAMPLES` timed calls of `round_trip` [ns], with the ticks after `tick`.
fn timed(tick: &mut u64, round_trip: &mut impl FnMut(u64)) -> Vec<u64> {
    (0..SAMPLES)
        .map(|_| {
            *tick += 1;
            let t0 = Instant::now();
            round_trip(*tick);
            t0.elapsed().as_nanos() as u64
        })
        .collect()
}

/// `NAME over N samples: p50 …, p99 …, max …` in µs, p50 and p99 with `digits` decimals.
fn print_percentiles(name: &str, samples: &mut [u64], digits: usize) {
    samples.sort_unstable();
    let q = |p: f64| samples[((samples.len() - 1) as f64 * p) as usize] as f64 / 1000.0;
    println!(
        "{name} over {} samples: p50 {:.*} µs, p99 {:.*} µs, max {:.1} µs",
        samples.len(),
        digits,
        q(0.5),
        digits,
        q(0.99),
        q(1.0)
    );
}

/// One page of shared memory (a memfd, inherited by the child through its number in
/// `IPC_FD`): the floor variants' words, each on its own 128-byte pair of cache lines.
struct Shm {
    base: *mut u8,
    fd: RawFd,
}

const SHM_BYTES: usize = 4096;
/// Offsets of the words: the one-line ping-pong, the two-line ping and pong, the futex word.
const ONE_LINE: usize = 0;
const PING: usize = 128;
const PONG: usize = 256;
const FUTEX: usize = 384;

impl Shm {
    fn create() -> Self {
        // SAFETY: a NUL-terminated name; no MFD_CLOEXEC, so the child inherits the fd.
        let fd = unsafe { libc::memfd_create(c"ipc-roundtrip".as_ptr(), 0) };
        assert!(fd >= 0, "memfd_create: {}", std::io::Error::last_os_error());
        // SAFETY: our fd.
        let r = unsafe { libc::ftruncate(fd, SHM_BYTES as libc::off_t) };
        assert_eq!(r, 0, "ftruncate: {}", std::io::Error::last_os_error());
        Self::map(fd)
    }

    fn inherited() -> Self {
        let fd = std::env::var("IPC_FD").unwrap().parse().unwrap();
        Self::map(fd)
    }

    fn map(fd: RawFd) -> Self {
        // SAFETY: a fresh shared mapping of the whole (zero-filled) file.
        let base = unsafe {
            libc::mmap(
                core::ptr::null_mut(),
                SHM_BYTES,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                fd,
                0,
            )
        };
        assert_ne!(base, libc::MAP_FAILED, "mmap");
        Self {
            base: base.cast(),
            fd,
        }
    }

    fn u64_at(&self, offset: usize) -> &AtomicU64 {
        // SAFETY: in the mapping, 8-aligned (page base + multiple of 128); the mapping lives as
        // long as `self`, and both processes touch it through atomics only.
        unsafe { &*self.base.add(offset).cast::<AtomicU64>() }
    }

    fn u32_at(&self, offset: usize) -> &AtomicU32 {
        // SAFETY: as `u64_at`.
        unsafe { &*self.base.add(offset).cast::<AtomicU32>() }
    }

    fn env(&self) -> [(&'static str, String); 1] {
        [("IPC_FD", self.fd.to_string())]
    }
}

fn futex_wait(word: &AtomicU32, seen: u32) {
    // SAFETY: a shared (not private) futex on a live, aligned word; no timeout. It returns at
    // once when the word no longer holds `seen`.
    unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAIT,
            seen,
            core::ptr::null::<libc::timespec>(),
            core::ptr::null::<u32>(),
            0u32,
        );
    }
}

fn futex_wake(word: &AtomicU32) {
    // SAFETY: as `futex_wait`; wakes at most one waiter (the other process).
    unsafe {
        libc::syscall(
            libc::SYS_futex,
            word.as_ptr(),
            libc::FUTEX_WAKE,
            1u32,
            core::ptr::null::<libc::timespec>(),
            core::ptr::null::<u32>(),
            0u32,
        );
    }
}

/// The child of the floor variants.
fn floor_echo(variant: &str) {
    match variant {
        "spin1" => {
            let shm = Shm::inherited();
            let w = shm.u64_at(ONE_LINE);
            // Answers every odd value with the next even one.
            loop {
                let v = w.load(Ordering::Acquire);
                if v == STOP {
                    return;
                }
                if v & 1 == 1 {
                    w.store(v + 1, Ordering::Release);
                } else {
                    std::hint::spin_loop();
                }
            }
        }
        "spin2" => {
            let shm = Shm::inherited();
            let (ping, pong) = (shm.u64_at(PING), shm.u64_at(PONG));
            let mut last = 0;
            loop {
                let v = ping.load(Ordering::Acquire);
                if v == STOP {
                    return;
                }
                if v != last {
                    pong.store(v, Ordering::Release);
                    last = v;
                } else {
                    std::hint::spin_loop();
                }
            }
        }
        "futex" => {
            let shm = Shm::inherited();
            let w = shm.u32_at(FUTEX);
            loop {
                let v = w.load(Ordering::Acquire);
                if v == STOP32 {
                    return;
                }
                if v & 1 == 1 {
                    w.store(v + 1, Ordering::Release);
                    futex_wake(w);
                } else {
                    futex_wait(w, v);
                }
            }
        }
        "pipe" => {
            let fds: Vec<RawFd> = std::env::var("IPC_PIPES")
                .unwrap()
                .split(',')
                .map(|f| f.parse().unwrap())
                .collect();
            let (ping_r, pong_w) = (fds[0], fds[1]);
            let mut buf = [0u8; 8];
            loop {
                // SAFETY: our inherited fds and an 8-byte buffer.
                let n = unsafe { libc::read(ping_r, buf.as_mut_ptr().cast(), 8) };
                if n != 8 || u64::from_ne_bytes(buf) == STOP {
                    return;
                }
                // SAFETY: as above.
                unsafe { libc::write(pong_w, buf.as_ptr().cast(), 8) };
            }
        }
        _ => unreachable!("unknown floor variant {variant}"),
    }
}

fn floor_variants() {
    measure("clock alone (two Instant::now)", |_| {});

    let shm = Shm::create();
    {
        let w = shm.u64_at(ONE_LINE);
        let mut child = spawn("spin1", &shm.env());
        measure("floor: spin, one shared cache line", |t| {
            let v = 2 * t + 1;
            w.store(v, Ordering::Release);
            while w.load(Ordering::Acquire) != v + 1 {
                std::hint::spin_loop();
            }
        });
        w.store(STOP, Ordering::Release);
        let _ = child.wait();
    }
    {
        let (ping, pong) = (shm.u64_at(PING), shm.u64_at(PONG));
        let mut child = spawn("spin2", &shm.env());
        measure(
            "floor: spin, two cache lines (one written by each side)",
            |t| {
                ping.store(t, Ordering::Release);
                while pong.load(Ordering::Acquire) != t {
                    std::hint::spin_loop();
                }
            },
        );
        ping.store(STOP, Ordering::Release);
        let _ = child.wait();
    }
    {
        let w = shm.u32_at(FUTEX);
        let mut child = spawn("futex", &shm.env());
        measure("wake-up: futex on the shared word, both sides sleep", |t| {
            let v = (2 * t + 1) as u32;
            w.store(v, Ordering::Release);
            futex_wake(w);
            loop {
                let now = w.load(Ordering::Acquire);
                if now == v + 1 {
                    break;
                }
                futex_wait(w, now);
            }
        });
        w.store(STOP32, Ordering::Release);
        futex_wake(w);
        let _ = child.wait();
    }
    {
        let mut ping = [0; 2];
        let mut pong = [0; 2];
        // SAFETY: two-element arrays; no O_CLOEXEC, so the child inherits the fds.
        unsafe {
            assert_eq!(libc::pipe(ping.as_mut_ptr()), 0);
            assert_eq!(libc::pipe(pong.as_mut_ptr()), 0);
        }
        let mut child = spawn("pipe", &[("IPC_PIPES", format!("{},{}", ping[0], pong[1]))]);
        let (ping_w, pong_r) = (ping[1], pong[0]);
        let mut buf = [0u8; 8];
        let send = |v: u64| {
            // SAFETY: our pipe and an 8-byte buffer.
            unsafe { libc::write(ping_w, v.to_ne_bytes().as_ptr().cast(), 8) };
        };
        measure("wake-up: a pipe each way, both sides block in read", |t| {
            send(t);
            // SAFETY: as above.
            let n = unsafe { libc::read(pong_r, buf.as_mut_ptr().cast(), 8) };
            assert_eq!(n, 8);
        });
        send(STOP);
        let _ = child.wait();
        for fd in ping.into_iter().chain(pong) {
            // SAFETY: our fds, not used after this.
            unsafe { libc::close(fd) };
        }
    }
}

/// A message of an iceoryx2 variant: it carries the round trip's tick.
trait Msg: core::fmt::Debug + ZeroCopySend + Copy + Default + 'static {
    fn tick(&self) -> u64;
    fn set_tick(&mut self, tick: u64);
}

impl Msg for u64 {
    fn tick(&self) -> u64 {
        *self
    }
    fn set_tick(&mut self, tick: u64) {
        *self = tick;
    }
}

impl Msg for Actuation {
    fn tick(&self) -> u64 {
        self.tick
    }
    fn set_tick(&mut self, tick: u64) {
        self.tick = tick;
    }
}

impl Msg for SensorFrame {
    fn tick(&self) -> u64 {
        self.tick
    }
    fn set_tick(&mut self, tick: u64) {
        self.tick = tick;
    }
}

/// How both sides of an iceoryx2 variant receive.
#[derive(Clone, Copy, PartialEq)]
enum Recv {
    /// Poll, copying the message out (`recv_into`).
    Copy,
    /// Poll, reading the tick where the message lies (`recv_with`).
    InPlace,
    /// Sleep on the topic's listener until the message is there (`recv_timeout`).
    Sleep,
    /// Poll for up to [`SPIN`], then sleep as `Sleep` (`set_spin`, `recv_timeout`).
    SpinThenSleep,
}

impl Recv {
    fn sleeps(self) -> bool {
        matches!(self, Recv::Sleep | Recv::SpinThenSleep)
    }
}

/// The work of the `-work` variants' echo before it replies (about a plant step).
const WORK: Duration = Duration::from_micros(20);

fn spin() -> Duration {
    std::env::var("IPC_SPIN_US")
        .ok()
        .and_then(|v| v.parse().ok())
        .map(Duration::from_micros)
        .unwrap_or(SPIN)
}

/// The spin of `Recv::SpinThenSleep`.
const SPIN: Duration = Duration::from_micros(50);

/// Topics on which the publisher does not notify (no event service), with the same queue
/// depth and service settings as the real ones.
const QUIET_OUT: Topic = Topic::ControllerTiming;
const QUIET_BACK: Topic = Topic::PlantTiming;

/// The echo side of an iceoryx2 variant: `A` in on `out`, `B` back on `back`.
fn ice_echo<A: Msg, B: Msg>(run: &str, out: Topic, back: Topic, recv: Recv, work: Duration) {
    let bus = Bus::new(run, "echo").unwrap();
    let ping = bus.subscriber::<A>(out).unwrap();
    let pong = bus.publisher::<B>(back).unwrap();
    if recv == Recv::SpinThenSleep {
        ping.set_spin(spin());
    }
    let mut reply = B::default();
    let mut msg = A::default();
    loop {
        let tick = match recv {
            Recv::Copy => ping.recv_into(&mut msg).unwrap().then(|| msg.tick()),
            Recv::InPlace => ping.recv_with(|a| a.tick()).unwrap(),
            Recv::Sleep | Recv::SpinThenSleep => ping
                .recv_timeout(&mut msg, Duration::from_secs(1))
                .unwrap()
                .then(|| msg.tick()),
        };
        match tick {
            Some(STOP) => return,
            Some(t) => {
                let t0 = Instant::now();
                while t0.elapsed() < work {
                    std::hint::spin_loop();
                }
                reply.set_tick(t);
                pong.send(&reply).unwrap();
            }
            None if recv.sleeps() => {}
            None => std::hint::spin_loop(),
        }
    }
}

/// False when `IPC_ONLY` (a comma-separated list of iceoryx2 variants, e.g.
/// `ice-sleep,ice-spin-sleep`) is set and does not name `variant`; with `IPC_ONLY` set the
/// floor and one-process variants are skipped too. For looking at a few variants alone; the
/// full run prints them all.
fn selected(variant: &str) -> bool {
    match std::env::var("IPC_ONLY") {
        Ok(only) => only.split(',').any(|v| v == variant),
        Err(_) => true,
    }
}

fn ice_run(variant: &str) -> String {
    format!("{RUN_ID}-{variant}")
}

/// Runs the child of iceoryx2 `variant`.
fn ice_echo_variant(variant: &str) {
    let run = ice_run(variant);
    let (q_out, q_back) = (QUIET_OUT, QUIET_BACK);
    let (out, back) = (Topic::Actuation, Topic::Sensors);
    match variant {
        "ice-copy" => {
            ice_echo::<Actuation, SensorFrame>(&run, q_out, q_back, Recv::Copy, Duration::ZERO)
        }
        "ice-in-place" => {
            ice_echo::<Actuation, SensorFrame>(&run, q_out, q_back, Recv::InPlace, Duration::ZERO)
        }
        "ice-u64" => ice_echo::<u64, u64>(&run, q_out, q_back, Recv::Copy, Duration::ZERO),
        "ice-u64-notify" => ice_echo::<u64, u64>(&run, out, back, Recv::Copy, Duration::ZERO),
        "ice-sleep" => {
            ice_echo::<Actuation, SensorFrame>(&run, out, back, Recv::Sleep, Duration::ZERO)
        }
        "ice-spin-sleep" => {
            ice_echo::<Actuation, SensorFrame>(&run, out, back, Recv::SpinThenSleep, Duration::ZERO)
        }
        "ice-sleep-work" => ice_echo::<Actuation, SensorFrame>(&run, out, back, Recv::Sleep, WORK),
        "ice-spin-sleep-work" => {
            ice_echo::<Actuation, SensorFrame>(&run, out, back, Recv::SpinThenSleep, WORK)
        }
        _ => unreachable!("unknown iceoryx2 variant {variant}"),
    }
}

/// The measuring side of an iceoryx2 variant.
fn ice_measure<A: Msg, B: Msg>(variant: &str, name: &str, out: Topic, back: Topic, recv: Recv) {
    if !selected(variant) {
        return;
    }
    let bus = Bus::new(&ice_run(variant), "bench").unwrap();
    let ping = bus.publisher::<A>(out).unwrap();
    let pong = bus.subscriber::<B>(back).unwrap();
    if recv == Recv::SpinThenSleep {
        pong.set_spin(spin());
    }
    let mut child = spawn(variant, &[]);
    ping.wait_for_subscribers(1, Duration::from_secs(20))
        .unwrap();
    let mut a = A::default();
    let mut b = Box::<B>::default();
    measure(name, |tick| {
        a.set_tick(tick);
        ping.send(&a).unwrap();
        loop {
            let got = match recv {
                Recv::Copy => pong.recv_into(&mut b).unwrap().then(|| b.tick()),
                Recv::InPlace => pong.recv_with(|b| b.tick()).unwrap(),
                Recv::Sleep | Recv::SpinThenSleep => pong
                    .recv_timeout(&mut b, Duration::from_secs(5))
                    .unwrap()
                    .then(|| b.tick()),
            };
            match got {
                Some(t) if t == tick => return,
                _ if !recv.sleeps() => std::hint::spin_loop(),
                _ => {}
            }
        }
    });
    a.set_tick(STOP);
    let _ = ping.send(&a);
    let _ = child.wait();
}

/// iceoryx2's own cost without a second core: one process sends on a topic and receives on
/// it, so no cache line moves between cores. `IPC_PROFILE_LOCAL=1` runs only the `u64` loop,
/// for 5 s, for `perf record`.
fn ice_local<T: Msg>(name: &str, recv: Recv) {
    if std::env::var_os("IPC_ONLY").is_some() {
        return;
    }
    let run = format!("{RUN_ID}-local{}", std::process::id());
    let bus = Bus::new(&run, "bench").unwrap();
    let out = bus.publisher::<T>(QUIET_OUT).unwrap();
    let inbox = bus.subscriber::<T>(QUIET_OUT).unwrap();
    out.connect().unwrap();
    let mut msg = T::default();
    let mut back = Box::<T>::default();
    let mut one = |tick: u64| {
        msg.set_tick(tick);
        out.send(&msg).unwrap();
        let got = match recv {
            Recv::InPlace => inbox.recv_with(|m| m.tick()).unwrap(),
            _ => inbox.recv_into(&mut back).unwrap().then(|| back.tick()),
        };
        assert_eq!(got, Some(tick));
    };
    if std::env::var_os("IPC_PROFILE_LOCAL").is_some() {
        let t0 = Instant::now();
        let mut tick = 0;
        while t0.elapsed() < Duration::from_secs(5) {
            tick += 1;
            one(tick);
        }
        println!("{name}: {tick} sends and receives in 5 s");
        return;
    }
    measure(name, one);
}

fn ice_variants() {
    ice_local::<u64>(
        "iceoryx2 in one process, u64: send, then receive",
        Recv::Copy,
    );
    let name = "iceoryx2 in one process, SensorFrame: send, then receive copied out";
    ice_local::<SensorFrame>(name, Recv::Copy);
    let name = "iceoryx2 in one process, SensorFrame: send, then receive read in place";
    ice_local::<SensorFrame>(name, Recv::InPlace);
    let (out, back) = (QUIET_OUT, QUIET_BACK);
    let name = "iceoryx2, Actuation out / SensorFrame back, no notify, copied out";
    ice_measure::<Actuation, SensorFrame>("ice-copy", name, out, back, Recv::Copy);
    let name = "iceoryx2, Actuation out / SensorFrame back, no notify, read in place";
    ice_measure::<Actuation, SensorFrame>("ice-in-place", name, out, back, Recv::InPlace);
    let name = "iceoryx2, u64 both ways, no notify, copied out";
    ice_measure::<u64, u64>("ice-u64", name, out, back, Recv::Copy);
    let (out, back) = (Topic::Actuation, Topic::Sensors);
    let name = "iceoryx2, u64 both ways, notify on each send, polled";
    ice_measure::<u64, u64>("ice-u64-notify", name, out, back, Recv::Copy);
    let name = "iceoryx2, Actuation / SensorFrame, notify, both sides sleep on the listener";
    ice_measure::<Actuation, SensorFrame>("ice-sleep", name, out, back, Recv::Sleep);
    let name = "iceoryx2, Actuation / SensorFrame, notify, both sides poll up to 50 µs, then sleep";
    ice_measure::<Actuation, SensorFrame>("ice-spin-sleep", name, out, back, Recv::SpinThenSleep);
    let name = "iceoryx2, Actuation / SensorFrame, notify, both sleep; the echo works 20 µs first";
    ice_measure::<Actuation, SensorFrame>("ice-sleep-work", name, out, back, Recv::Sleep);
    let name = "iceoryx2, Actuation / SensorFrame, notify, both poll 50 µs, then sleep; the echo works 20 µs first";
    let recv = Recv::SpinThenSleep;
    ice_measure::<Actuation, SensorFrame>("ice-spin-sleep-work", name, out, back, recv);
}

fn main() {
    if let Some(variant) = std::env::var_os("IPC_ECHO") {
        die_with_parent();
        match variant.to_str().unwrap() {
            "1" => echo(),
            v if v.starts_with("ice-") => ice_echo_variant(v),
            v => floor_echo(v),
        }
        return;
    }
    if std::env::var_os("IPC_PROFILE_LOCAL").is_some() {
        ice_local::<u64>("iceoryx2 in one process, u64", Recv::Copy);
        return;
    }
    println!(
        "message sizes: Actuation {} bytes, SensorFrame {} bytes",
        size_of::<Actuation>(),
        size_of::<SensorFrame>()
    );
    let bus = Bus::new(RUN_ID, "bench").unwrap();
    let ping = bus.publisher::<Actuation>(Topic::Actuation).unwrap();
    let pong = bus.subscriber::<SensorFrame>(Topic::Sensors).unwrap();
    let mut child = spawn("1", &[]);
    ping.wait_for_subscribers(1, Duration::from_secs(20))
        .unwrap();
    let mut frame = Box::<SensorFrame>::default();
    let mut tick = 0u64;
    let mut round_trip = |tick: u64| {
        let a = Actuation {
            tick,
            ..Default::default()
        };
        ping.send(&a).unwrap();
        loop {
            if pong.recv_into(&mut frame).unwrap() && frame.tick == tick {
                return;
            }
            std::hint::spin_loop();
        }
    };
    // Warm up the connection in both directions.
    for _ in 0..1000 {
        tick += 1;
        round_trip(tick);
    }
    let mut c = Criterion::default().configure_from_args();
    c.bench_function(
        "iceoryx2 round trip (Actuation out, SensorFrame back)",
        |b| {
            b.iter(|| {
                tick += 1;
                round_trip(tick)
            })
        },
    );
    let mut samples = timed(&mut tick, &mut round_trip);
    print_percentiles("iceoryx2 round trip", &mut samples, 1);
    let _ = ping.send(&Actuation {
        tick: u64::MAX,
        ..Default::default()
    });
    let _ = child.wait();
    // The variants run after the echo above has stopped: a third spinning process on two cores
    // would share a core with one of the two measured.
    if std::env::var_os("IPC_ONLY").is_none() {
        floor_variants();
    }
    ice_variants();
    c.final_summary();
}
