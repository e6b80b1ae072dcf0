//! One iceoryx2 round trip between two processes: this process publishes an `Actuation` on one
//! service, a child process (this same binary, re-executed) copies it back on another, and the
//! time until it returns is measured. Prints criterion's estimate, then p50 / p99 / max of
//! 20 000 timed round trips of its own (criterion reports means and medians only).
use criterion::Criterion;
use ipc_types::bus::{Bus, Topic};
use ipc_types::{Actuation, SensorFrame};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const RUN_ID: &str = "bench-roundtrip";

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

fn main() {
    if std::env::var_os("IPC_ECHO").is_some() {
        echo();
        return;
    }
    let bus = Bus::new(RUN_ID, "bench").unwrap();
    let ping = bus.publisher::<Actuation>(Topic::Actuation).unwrap();
    let pong = bus.subscriber::<SensorFrame>(Topic::Sensors).unwrap();
    let mut child = Command::new(std::env::current_exe().unwrap())
        .env("IPC_ECHO", "1")
        .stdout(Stdio::null())
        .spawn()
        .expect("start the echo process");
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
    let mut samples: Vec<u64> = (0..20_000)
        .map(|_| {
            tick += 1;
            let t0 = Instant::now();
            round_trip(tick);
            t0.elapsed().as_nanos() as u64
        })
        .collect();
    samples.sort_unstable();
    let q = |p: f64| samples[((samples.len() - 1) as f64 * p) as usize] as f64 / 1000.0;
    println!(
        "iceoryx2 round trip over 20000 samples: p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        q(0.5),
        q(0.99),
        q(1.0)
    );
    let _ = ping.send(&Actuation {
        tick: u64::MAX,
        ..Default::default()
    });
    let _ = child.wait();
    c.final_summary();
}
