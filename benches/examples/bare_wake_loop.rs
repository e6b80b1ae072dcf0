//! The controller's wake-up and nothing else (issue 16): SCHED_FIFO and mlockall as the
//! controller asks for them (`ipc_types::process::setup_realtime`), then every period
//! `process::sleep_until_ns` to the absolute deadline and `monotonic_ns() − deadline`, as
//! controller.rs measures it. Run it beside cyclictest, pinned to the same CPU and to the other,
//! to see how much of a gap between the controller and cyclictest is the CPU rather than the
//! controller:
//!
//! ```sh
//! cargo build --release -p benches --example bare_wake_loop
//! cyclictest -m -p 80 -i 20000 -l 1000 -q -a 1 & taskset -c 1 target/release/examples/bare_wake_loop 1000
//! ```
//!
//! Arguments: periods (default 1000), period in µs (default 20 000), FIFO priority (default 80).
//! Prints p50 / p99 / max of the wake-up latency [µs].
use ipc_types::process;

fn main() {
    let arg = |i: usize, d: u64| -> u64 {
        std::env::args().nth(i).map_or(d, |v| {
            v.parse().unwrap_or_else(|_| {
                eprintln!("bare_wake_loop: argument {i} must be a whole number, got '{v}'");
                std::process::exit(2)
            })
        })
    };
    let (n, period_us, prio) = (arg(1, 1000).max(1), arg(2, 20_000).max(1), arg(3, 80));
    let rt = process::setup_realtime(prio as u32, true, -1);
    for w in &rt.warnings {
        eprintln!("bare_wake_loop: {w}");
    }
    let period = period_us * 1000;
    let mut lat: Vec<u64> = Vec::with_capacity(n as usize);
    let mut next = process::monotonic_ns() + period;
    for _ in 0..n {
        process::sleep_until_ns(next);
        lat.push(process::monotonic_ns().saturating_sub(next));
        next += period;
    }
    lat.sort_unstable();
    let q = |p: f64| lat[((lat.len() - 1) as f64 * p) as usize] as f64 / 1000.0;
    println!(
        "bare wake-up loop, {n} periods of {period_us} µs (fifo {}, locked {}): p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs",
        rt.fifo,
        rt.locked,
        q(0.5),
        q(0.99),
        q(1.0)
    );
}
