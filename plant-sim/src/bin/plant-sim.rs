//! The plant-sim process: owns the truth (truck, world, sensors), publishes one sensor frame
//! per control tick and applies the controller's latest command. In lockstep it is the clock
//! master and advances only when the controller has answered the current tick.

use clap::Parser;
use ipc_types::alloc_count::{self, CountingAlloc};
use ipc_types::bus::{Bus, Inbox, Topic};
use ipc_types::can::CanBusFrame;
use ipc_types::latency::LatencyHistogram;
use ipc_types::process;
use ipc_types::{Actuation, Header, Outcome, PlantTiming, SensorFrame, Source, Truth};
use plant_sim::can_io::SocketCanBus;
use plant_sim::ecu::Ecu;
use plant_sim::Plant;
use std::path::PathBuf;
use std::time::Duration;

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

/// The truck plant simulator (truth, world, sensors, ECU side).
///
/// It simulates the truck of section 2.3 and the scenario's world, publishes a sensor frame
/// (GPS, wheel speed, IMU, radar) every control period and applies the controller's latest
/// actuation. In lockstep (default) it waits for the controller's answer to every tick; with
/// --realtime it runs on the wall clock from the controller's first answer on and, when no fresh
/// command arrives for three periods, brings the truck to a controlled stop. Start the
/// controller and the planner with the same SCENARIO and --run-id (or let `truck-sim run` do it).
#[derive(Parser)]
#[command(name = "plant-sim", verbatim_doc_comment, after_help = AFTER_HELP)]
struct Cli {
    /// The scenario (the same file for the controller and the planner)
    #[arg(value_name = "SCENARIO.toml")]
    scenario: PathBuf,
    /// iceoryx2 services are truck/ID/...
    #[arg(long, value_name = "ID", default_value = "manual")]
    run_id: String,
    /// Wall-clock mode (absolute-deadline loop on CLOCK_MONOTONIC)
    #[arg(long)]
    realtime: bool,
    /// Override the scenario's seed
    #[arg(long, value_name = "N")]
    seed: Option<u64>,
    /// A recorder (truck-sim) subscribes too: wait for it as well
    #[arg(long)]
    recorder: bool,
    /// Where the commands come from
    ///
    /// can: take the commands from CAN frames through the ECU model (bad counter or
    /// checksum: ignored and counted; no valid command for three periods: controlled
    /// stop) instead of the iceoryx2 actuation service. The frames come from --can
    /// IFACE (SocketCAN) or, without it, from the iceoryx2 virtual bus that
    /// truck-sim's CAN sender feeds.
    #[arg(
        long,
        value_enum,
        value_name = "FROM",
        default_value = "iceoryx2",
        verbatim_doc_comment
    )]
    actuation: ActuationFrom,
    /// SocketCAN interface for --actuation can
    #[arg(long, value_name = "IFACE")]
    can: Option<String>,
}

/// Where the plant takes its commands from (`--actuation`).
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ActuationFrom {
    /// The iceoryx2 actuation service
    Iceoryx2,
    /// CAN frames through the ECU model
    Can,
}

const AFTER_HELP: &str = "\
Output:
  stdout: a start line (scenario, run id, mode, what it waits for) and, at the end, a
  summary (outcome, sim time, goal error, collisions, wake-up p50/p99/max in realtime,
  allocations after init); stderr: a progress line about once a second, errors.

Exit codes:
  0  the run ended with an outcome (goal reached, timeout, collision, ...), or
     SIGINT/SIGTERM arrived
  2  it could not start (bad arguments or scenario, no controller for 30 s), or the
     controller is gone before the run ended (its process died: noticed within about
     1 s; in lockstep also when it fell silent for 30 s)
";

fn main() {
    process::child_main("plant-sim", Cli::parse, run);
}

fn run(args: &Cli) -> Result<(), String> {
    let mut loaded = config::load_scenario(&args.scenario).map_err(|e| e.to_string())?;
    if let Some(s) = args.seed {
        loaded.scenario.seed = s;
    }
    let realtime = args.realtime;
    let rec = usize::from(args.recorder);
    let run_id = args.run_id.as_str();
    println!(
        "plant-sim: scenario {}, seed {}, run id {run_id}, {} mode; waiting for the controller{} (30 s)",
        loaded.scenario.name,
        loaded.scenario.seed,
        if realtime { "realtime" } else { "lockstep" },
        if rec == 1 { " and the recorder" } else { "" },
    );
    let mut plant = Plant::new(&loaded.scenario, &loaded.params).map_err(|e| e.to_string())?;
    let bus = Bus::new(run_id, "plant-sim").map_err(|e| e.to_string())?;
    let sensors = bus
        .publisher::<SensorFrame>(Topic::Sensors)
        .map_err(|e| e.to_string())?;
    let truth_out = bus
        .publisher::<Truth>(Topic::Truth)
        .map_err(|e| e.to_string())?;
    let actuation = bus
        .subscriber::<Actuation>(Topic::Actuation)
        .map_err(|e| e.to_string())?;
    let timing = bus
        .publisher::<PlantTiming>(Topic::PlantTiming)
        .map_err(|e| e.to_string())?;
    let mut can_in = match args.actuation {
        ActuationFrom::Iceoryx2 => None,
        ActuationFrom::Can => Some(CanIn::new(&bus, args.can.as_deref(), plant.period_ns())?),
    };
    sensors
        .wait_for_subscribers(1 + rec, Duration::from_secs(30))
        .map_err(|e| format!("{e} (is the controller running?)"))?;
    truth_out
        .wait_for_subscribers(rec, Duration::from_secs(30))
        .map_err(|e| e.to_string())?;
    timing
        .wait_for_subscribers(rec, Duration::from_secs(30))
        .map_err(|e| e.to_string())?;
    for o in [sensors.connect(), truth_out.connect(), timing.connect()] {
        o.map_err(|e| e.to_string())?;
    }
    actuation
        .wait_for_publishers(1, Duration::from_secs(30))
        .map_err(|e| format!("{e} (is the controller running?)"))?;

    let mut frame: Box<SensorFrame> = Box::default();
    let mut truth: Box<Truth> = Box::default();
    let mut cmd = Actuation::default();
    plant.initial_frame(&mut frame);
    plant.fill_truth(&mut truth);
    truth_out.send(&truth).map_err(|_| "truth send failed")?;
    sensors.send(&frame).map_err(|_| "sensor send failed")?;

    let period = plant.period_ns();
    let mut latest: Option<Actuation> = None;
    if realtime {
        // The wall clock starts once the controller has answered the initial frame: its first
        // tick (page faults, first plan request) must not count as a stale command, as an ECU
        // does not hand over to a controller that has not spoken yet.
        let t0 = plant.sim_time_ns();
        if let Some(c) = &mut can_in {
            c.wait_tick(t0, Duration::from_secs(30))?;
        } else {
            latest = Some(answer_to(&actuation, plant.tick(), &mut cmd)?);
        }
    }
    let t_start = process::monotonic_ns();
    let mut wake_hist: Box<LatencyHistogram> = Box::default();
    let mut pt = PlantTiming::default();
    let mut allocs_at_init = alloc_count::allocations();
    let mut first = true;
    let mut next_progress = t_start + 1_000_000_000;
    // Realtime: sleep to the period's absolute deadline and measure how late the wake-up was.
    let wake = |k: u64, pt: &mut PlantTiming| {
        let deadline = t_start + (k + 1) * period;
        process::sleep_until_ns(deadline);
        pt.wakeup_latency_ns = process::monotonic_ns().saturating_sub(deadline);
    };
    loop {
        if process::terminate_requested() {
            summary(
                &plant,
                "terminated by a signal",
                realtime,
                &wake_hist,
                allocs_at_init,
            );
            return Ok(());
        }
        let k = plant.tick();
        let fresh = if let Some(c) = &mut can_in {
            if realtime {
                wake(k, &mut pt);
                c.poll(plant.sim_time_ns(), Duration::ZERO)?;
            } else {
                c.wait_tick(plant.sim_time_ns(), Duration::from_secs(30))?;
            }
            // The iceoryx2 actuation service is not used in this mode, but the controller
            // still publishes on it (and blocks once this queue is full, after 1024 ticks).
            while actuation
                .recv_into(&mut cmd)
                .map_err(|_| "actuation service gone")?
            {}
            c.ecu
                .command(plant.sim_time_ns())
                .map(|cc| cc.to_actuation(ipc_types::Header::default(), k))
        } else if realtime {
            wake(k, &mut pt);
            while actuation
                .recv_into(&mut cmd)
                .map_err(|_| "actuation service gone")?
            {
                latest = Some(cmd);
            }
            // The ECUs accept a command for three periods, then stop the truck.
            latest.filter(|c| c.tick + 3 > k)
        } else {
            // Lockstep: wait for the answer to tick k.
            match answer_to(&actuation, k, &mut cmd) {
                Ok(c) => Some(c),
                Err(_) if process::terminate_requested() => continue,
                Err(e) => return Err(e),
            }
        };
        let t0 = process::monotonic_ns();
        let outcome = plant.advance(fresh.as_ref(), &mut frame);
        plant.fill_truth(&mut truth);
        truth_out.send(&truth).map_err(|_| "truth send failed")?;
        sensors.send(&frame).map_err(|_| "sensor send failed")?;
        if realtime {
            wake_hist.record(pt.wakeup_latency_ns);
        }
        pt.header = Header::new(Source::PlantSim, k, frame.header.sim_time_ns);
        pt.tick = k;
        pt.step_ns = process::monotonic_ns() - t0;
        pt.allocations_after_init = alloc_count::allocations() - allocs_at_init;
        timing.send(&pt).map_err(|_| "timing send failed")?;
        if first {
            first = false;
            allocs_at_init = alloc_count::allocations();
        }
        if outcome != Outcome::Running {
            summary(
                &plant,
                outcome.as_str(),
                realtime,
                &wake_hist,
                allocs_at_init,
            );
            // Keep the sensor publisher until the controller has read the end of run and left
            // (at most 2 s): in realtime it may still be a frame or two behind, and a publisher
            // that disappears under a running subscriber makes it reconnect (and allocate).
            let t_end = std::time::Instant::now();
            while actuation.publishers() > 0 && t_end.elapsed() < Duration::from_secs(2) {
                std::thread::sleep(Duration::from_millis(5));
            }
            return Ok(());
        }
        let now = process::monotonic_ns();
        if now >= next_progress {
            next_progress = now + 1_000_000_000;
            // Only once the commands have gone stale: listing the publishers allocates.
            if realtime && can_in.is_none() && fresh.is_none() && actuation.live_publishers() == 0 {
                summary(
                    &plant,
                    "the controller is gone",
                    realtime,
                    &wake_hist,
                    allocs_at_init,
                );
                return Err("the controller is gone (no live actuation publisher)".into());
            }
            let s = plant.state();
            let w = wake_hist.summary();
            eprintln!(
                "plant-sim: t = {:.1} s sim | x {:.1} y {:.1} v {:.1} m/s | {:.1} m to goal | wake-up p99 {:.0} µs (max {:.0}) | allocations after init {}",
                plant.sim_time_ns() as f64 * 1e-9,
                s.x,
                s.y,
                s.v,
                plant.goal_error().position_m,
                w.p99_us,
                w.max_us,
                pt.allocations_after_init
            );
        }
    }
}

/// The final line on stdout.
fn summary(plant: &Plant, why: &str, realtime: bool, wake: &LatencyHistogram, allocs_at_init: u64) {
    let allocs = alloc_count::allocations().saturating_sub(allocs_at_init);
    let e = plant.goal_error();
    let wake = if realtime {
        format!("wake-up {}", wake.summary())
    } else {
        "wake-up n/a (lockstep)".into()
    };
    println!(
        "plant-sim: {why} after {:.1} s sim ({} periods): goal error {:.2} m, {:.3} rad, {:.2} m/s | collisions {} ({} at fault) | {wake} | allocations after init {}",
        plant.sim_time_ns() as f64 * 1e-9,
        plant.tick(),
        e.position_m,
        e.heading_rad,
        e.speed_mps,
        plant.collisions(),
        plant.collisions_at_fault(),
        allocs
    );
}

/// Waits (up to 30 s) for the controller's answer to tick `k`, skipping older answers.
fn answer_to(
    actuation: &Inbox<Actuation>,
    k: u64,
    cmd: &mut Actuation,
) -> Result<Actuation, String> {
    let t0 = std::time::Instant::now();
    loop {
        // In slices of a second, to notice a controller that is gone (killed) without waiting
        // out the 30 s.
        let ok = actuation
            .recv_timeout(cmd, Duration::from_secs(1))
            .map_err(|_| "actuation service gone")?;
        if !ok {
            if actuation.live_publishers() == 0 {
                return Err(format!(
                    "the controller is gone (no live actuation publisher) at tick {k}"
                ));
            }
            if t0.elapsed() >= Duration::from_secs(30) || process::terminate_requested() {
                return Err(format!(
                    "no actuation for tick {k} within 30 s: is the controller running?"
                ));
            }
            continue;
        }
        if cmd.tick == k {
            return Ok(*cmd);
        }
    }
}

/// The ECU side of `--actuation can`: frames from SocketCAN or the iceoryx2 virtual bus into the
/// ECU model.
struct CanIn {
    ecu: Ecu,
    socket: Option<SocketCanBus>,
    bus: Option<Inbox<CanBusFrame>>,
    frame: CanBusFrame,
}

impl CanIn {
    fn new(bus: &Bus, iface: Option<&str>, period_ns: u64) -> Result<Self, String> {
        let (socket, vbus) = match iface {
            Some(i) => (
                Some(SocketCanBus::open(i).map_err(|e| format!("--can {i}: {e}"))?),
                None,
            ),
            None => (
                None,
                Some(
                    bus.subscriber::<CanBusFrame>(Topic::CanBus)
                        .map_err(|e| e.to_string())?,
                ),
            ),
        };
        Ok(Self {
            ecu: Ecu::new(period_ns),
            socket,
            bus: vbus,
            frame: CanBusFrame::default(),
        })
    }

    /// Feeds every frame that arrived (waiting up to `timeout` for the first); returns the
    /// sim time of the last frame fed.
    fn poll(&mut self, now_ns: u64, timeout: Duration) -> Result<Option<u64>, String> {
        let mut last = None;
        if let Some(s) = &self.socket {
            let mut wait = timeout;
            while let Some(f) = s
                .recv_timeout(wait)
                .map_err(|e| format!("CAN receive: {e}"))?
            {
                // SocketCAN frames carry no sim time: they belong to the current tick.
                let _ = self.ecu.on_frame(now_ns, &f);
                last = Some(now_ns);
                wait = Duration::ZERO;
            }
        } else if let Some(b) = &self.bus {
            let got = if timeout.is_zero() {
                b.recv_into(&mut self.frame)
                    .map_err(|_| "virtual CAN bus gone")?
            } else {
                b.recv_timeout(&mut self.frame, timeout)
                    .map_err(|_| "virtual CAN bus gone")?
            };
            if got {
                let _ = self.ecu.on_frame(self.frame.t_ns, &self.frame.frame);
                last = Some(self.frame.t_ns);
                while b
                    .recv_into(&mut self.frame)
                    .map_err(|_| "virtual CAN bus gone")?
                {
                    let _ = self.ecu.on_frame(self.frame.t_ns, &self.frame.frame);
                    last = Some(self.frame.t_ns);
                }
            }
        }
        Ok(last)
    }

    /// Lockstep: waits until the ECU has a complete command for the tick at `t_ns`.
    fn wait_tick(&mut self, t_ns: u64, timeout: Duration) -> Result<(), String> {
        let t0 = std::time::Instant::now();
        loop {
            if self.ecu.last_command_time_ns().is_some_and(|t| t >= t_ns) {
                return Ok(());
            }
            if t0.elapsed() > timeout {
                return Err(format!(
                    "no valid CAN command for t = {t_ns} ns within {timeout:?} (frames received {}, commands {}, last command at {:?} ns, decoder errors: {:?})",
                    self.ecu.frames_received(),
                    self.ecu.commands_received(),
                    self.ecu.last_command_time_ns(),
                    self.ecu.errors()
                ));
            }
            self.poll(t_ns, Duration::from_millis(20))?;
        }
    }
}
