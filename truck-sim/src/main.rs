//! `truck-sim`: runs a scenario end to end across three OS processes (plant-sim, controller,
//! planner), records every message, and writes the report; or checks a scenario.
//!
//! This crate is the evaluation side: it may read the truth, and it depends on both the
//! controller and the plant libraries, which never depend on each other.

use config::Loaded;
use ipc_types::bus::{Bus, Inbox, Outbox, Topic};
use ipc_types::can::CanBusFrame;
use ipc_types::process::{self, Args};
use ipc_types::{
    Actuation, ControllerState, ControllerTiming, Outcome, PathMsg, PlanRequest, PlannerTiming,
    PlantTiming, SensorFrame, Truth,
};
use plant_sim::can_io::CanOutput;
mod campaign;
mod eval;
mod generate;

use eval::RunRecord;
use serde::Serialize;
use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

const HELP: &str = "\
truck-sim — hierarchical MPC truck: run a scenario, check a scenario, generate scenario fields,
run a campaign of them.

USAGE:
    truck-sim run SCENARIO.toml [--out DIR] [--realtime] [--seed N] [--method M] [--can IFACE]
                  [--actuation iceoryx2|can] [--controller mpc|pure_pursuit]
    truck-sim plan SCENARIO.toml [--json FILE]
    truck-sim check SCENARIO.toml
    truck-sim generate OUTDIR --count N --seed S [--moving] [--jobs J]
    truck-sim campaign DIR [--jobs J] [--shard K/N] [--out OUT] [--controller mpc|pure_pursuit]
                       [--method M]
    truck-sim campaign --generate N --seed S [--moving] [same options]
    truck-sim campaign merge OUT1 OUT2 ... --out OUT

run     launches plant-sim, controller and planner as three OS processes (lockstep by default:
        deterministic, faster than real time), runs the scenario to its end, prints a summary
        and writes DIR/report.json, DIR/trajectory.svg, DIR/log/*.bin (every message, postcard,
        length-prefixed), DIR/can.log (candump format: every CAN frame sent) and each
        process's stderr in DIR/*.stderr.log.
        Default DIR: runs/<scenario name>/. Exit code 0 when the run completed (whatever its
        outcome), 1 when it was aborted (Ctrl-C or a process died), 2 when it could not start.
plan    runs the high-level planner once, offline, with every static obstacle of the scenario
        known; prints length, duration, objective, solve time and minimum clearance; --json
        writes the path. Exit code 0 when a collision-free path was found, 1 when not.
check   validates SCENARIO.toml and the parameters it pulls in; lists every problem.
generate
        writes N random scenario files OUTDIR/gen_<S>_<index>.toml (the distributions of the
        README, \"Generated fields\"; --moving adds one to three moving obstacles) and
        OUTDIR/fields.json, which labels each field feasible or infeasible by the planner's own
        hybrid A* search over every static obstacle (with the reason). The same N and S always
        give the same files. Exit code 0 when every file was written.
campaign
        runs every *.toml of DIR (sorted by file name; or N fields generated into OUT/fields
        first) as `truck-sim run FILE --controller C` child processes, J at a time (default:
        the number of cores), with a progress line on stderr. Writes OUT/campaign.json
        (outcomes, by feasible/infeasible field, collisions and at-fault collisions, clearance
        and timing percentiles, fields per minute, one row per run) and keeps the whole output of
        every run that did not reach its goal in OUT/failures/<name>/ with its scenario.toml
        and the command that re-runs it; prints a summary table. Default OUT: runs/campaign,
        default controller: mpc. --shard K/N runs the K-th of N contiguous equal slices of the
        sorted list (1-based: a batch scheduler's array job); `campaign merge` combines shards'
        campaign.json files into OUT/campaign.json. Ctrl-C stops the runs and writes what
        finished. Exit code 0 when every run completed (whatever its outcome), 1 when a run was
        aborted or the campaign interrupted, 2 on bad usage.

OPTIONS:
    --out DIR     output folder
    --realtime    wall-clock mode (SCHED_FIFO/mlockall when permitted, warnings when not)
    --seed N      override the scenario's seed
    --method M    override [controller] moving_obstacle_method: 1, 2, 3, 4 or auto
    --controller K
                  run: override [controller] kind: mpc (the low-level MPC) or pure_pursuit;
                  campaign: the controller of every run (default mpc)
    --jobs J      generate, campaign: parallel workers (default: the number of cores)
    --shard K/N   campaign: run the K-th of N slices
    --generate N  campaign: generate N fields with --seed S [--moving] into OUT/fields first
    --can IFACE   also send the CAN frames on this SocketCAN interface (default: vcan0 when it
                  exists; without one the frames travel on an iceoryx2 virtual bus)
    --actuation can
                  the plant takes its commands from the CAN frames (through its ECU model:
                  counter and checksum checks, controlled stop after three silent periods)
                  instead of the iceoryx2 actuation service
";

fn main() {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let args = match Args::parse(
        argv,
        &[
            "out",
            "seed",
            "method",
            "json",
            "can",
            "actuation",
            "controller",
            "count",
            "jobs",
            "shard",
            "generate",
        ],
    ) {
        Ok(a) => a,
        Err(e) => die(&e),
    };
    if args.flag("help") || args.positional.is_empty() {
        print!("{HELP}");
        return;
    }
    let cmd = args.positional[0].as_str();
    let code = match cmd {
        "check" => check(&args),
        "run" => run(&args),
        "plan" => plan(&args),
        "generate" => generate::command(&args),
        "campaign" => campaign::command(&args),
        other => die(&format!("unknown command {other:?}; see truck-sim --help")),
    };
    std::process::exit(code);
}

fn die(msg: &str) -> ! {
    eprintln!("truck-sim: {msg}");
    std::process::exit(2);
}

fn scenario_arg(args: &Args) -> PathBuf {
    match args.positional.get(1) {
        Some(p) if args.positional.len() == 2 => PathBuf::from(p),
        _ => die("expected exactly one SCENARIO.toml; see truck-sim --help"),
    }
}

fn load(path: &Path) -> Result<Loaded, String> {
    config::load_scenario(path).map_err(|e| e.to_string())
}

fn check(args: &Args) -> i32 {
    let unknown = args.unknown(&["help"]);
    if !unknown.is_empty() {
        die(&format!("unknown options {unknown:?}"));
    }
    let path = scenario_arg(args);
    match load(&path) {
        Ok(l) => {
            println!(
                "{}: ok — scenario {:?}, {} static and {} moving obstacles, goal ({:.1}, {:.1}), controller {:?}, {} Hz",
                path.display(),
                l.scenario.name,
                l.scenario.static_obstacles.len(),
                l.scenario.moving_obstacles.len(),
                l.scenario.goal.x,
                l.scenario.goal.y,
                l.params.controller.kind,
                l.params.controller.rate_hz
            );
            0
        }
        Err(e) => {
            eprint!("{e}");
            1
        }
    }
}

fn plan(args: &Args) -> i32 {
    let unknown = args.unknown(&["json", "help"]);
    if !unknown.is_empty() {
        die(&format!(
            "unknown options {unknown:?}; see truck-sim --help"
        ));
    }
    let path = scenario_arg(args);
    let loaded = match load(&path) {
        Ok(l) => l,
        Err(e) => {
            eprint!("{e}");
            die(&format!("{} is not a valid scenario", path.display()));
        }
    };
    let p = match planner::plan_offline(&loaded.scenario, &loaded.params) {
        Ok(p) => p,
        Err(e) => die(&format!("planner set-up: {e:?}")),
    };
    let r = &p.report;
    let ok = p.path.status == ipc_types::PathStatus::NewPath && r.min_clearance >= 0.0;
    println!(
        "{}: {} — length {:.1} m, duration {:.1} s, objective {:.3}, solve {:.1} ms (search {:.1} ms, {} SCP iterations, converged {}{}, KKT residual {:.2e}, step {:.2e}), min clearance {:.2} m, {} points",
        loaded.scenario.name,
        if ok { "path found" } else { "no collision-free path" },
        r.length,
        r.duration,
        r.objective,
        r.solve_time.as_secs_f64() * 1e3,
        r.search_time.as_secs_f64() * 1e3,
        r.iterations,
        r.converged,
        if r.objective_settled {
            " (objective settled)"
        } else {
            ""
        },
        r.kkt_residual,
        r.step_norm,
        r.min_clearance,
        p.path.count
    );
    if let Some(file) = args.value("json") {
        #[derive(Serialize)]
        struct Point {
            t: f64,
            x: f64,
            y: f64,
            heading: f64,
            speed: f64,
            curvature: f64,
        }
        #[derive(Serialize)]
        struct PlanJson<'a> {
            scenario: &'a str,
            found: bool,
            length_m: f64,
            duration_s: f64,
            objective: f64,
            solve_ms: f64,
            min_clearance_m: f64,
            iterations: u32,
            converged: bool,
            objective_settled: bool,
            kkt_residual: f64,
            step_norm: f64,
            points: Vec<Point>,
        }
        let j = PlanJson {
            scenario: &loaded.scenario.name,
            found: ok,
            length_m: r.length,
            duration_s: r.duration,
            objective: r.objective,
            solve_ms: r.solve_time.as_secs_f64() * 1e3,
            min_clearance_m: r.min_clearance,
            iterations: r.iterations,
            converged: r.converged,
            objective_settled: r.objective_settled,
            kkt_residual: r.kkt_residual,
            step_norm: r.step_norm,
            points: p
                .path
                .points()
                .iter()
                .map(|q| Point {
                    t: q.t,
                    x: q.x,
                    y: q.y,
                    heading: q.heading,
                    speed: q.speed,
                    curvature: q.curvature,
                })
                .collect(),
        };
        let text = serde_json::to_string_pretty(&j).expect("plan serializes");
        if let Err(e) = std::fs::write(file, text + "\n") {
            die(&format!("cannot write {file}: {e}"));
        }
    }
    if ok {
        0
    } else {
        1
    }
}

/// A length-prefixed postcard log of one topic.
struct TopicLog {
    w: BufWriter<File>,
    buf: Vec<u8>,
}

impl TopicLog {
    fn create(dir: &Path, topic: Topic) -> std::io::Result<Self> {
        let f = File::create(dir.join(format!("{}.bin", topic.name())))?;
        Ok(Self {
            w: BufWriter::with_capacity(1 << 16, f),
            buf: vec![0u8; 64 * 1024],
        })
    }
    fn write<T: Serialize>(&mut self, msg: &T) -> std::io::Result<()> {
        let used = postcard::to_slice(msg, &mut self.buf)
            .map_err(|e| std::io::Error::other(format!("postcard: {e}")))?
            .len();
        self.w.write_all(&(used as u32).to_le_bytes())?;
        self.w.write_all(&self.buf[..used])
    }
    fn flush(&mut self) {
        let _ = self.w.flush();
    }
}

struct Recorder {
    sensors: Inbox<SensorFrame>,
    actuation: Inbox<Actuation>,
    requests: Inbox<PlanRequest>,
    paths: Inbox<PathMsg>,
    states: Inbox<ControllerState>,
    truth: Inbox<Truth>,
    ctl_timing: Inbox<ControllerTiming>,
    plan_timing: Inbox<PlannerTiming>,
    plant_timing: Inbox<PlantTiming>,
    logs: [TopicLog; 6],
    rec: RunRecord,
    can: CanOutput,
    can_bus: Option<Outbox<CanBusFrame>>,
    can_seq: u64,
    finished: bool,
    // Scratch slots for the big messages.
    frame: Box<SensorFrame>,
    path: Box<PathMsg>,
    request: Box<PlanRequest>,
    state: Box<ControllerState>,
    truth_msg: Box<Truth>,
}

impl Recorder {
    fn new(bus: &Bus, dir: &Path, can: CanOutput) -> Result<Self, String> {
        let e = |e: ipc_types::bus::BusError| e.to_string();
        let io = |e: std::io::Error| format!("cannot write logs in {}: {e}", dir.display());
        std::fs::create_dir_all(dir).map_err(io)?;
        Ok(Self {
            sensors: bus.subscriber(Topic::Sensors).map_err(e)?,
            actuation: bus.subscriber(Topic::Actuation).map_err(e)?,
            requests: bus.subscriber(Topic::PlanRequest).map_err(e)?,
            paths: bus.subscriber(Topic::Path).map_err(e)?,
            states: bus.subscriber(Topic::ControllerState).map_err(e)?,
            truth: bus.subscriber(Topic::Truth).map_err(e)?,
            ctl_timing: bus.subscriber(Topic::ControllerTiming).map_err(e)?,
            plan_timing: bus.subscriber(Topic::PlannerTiming).map_err(e)?,
            plant_timing: bus.subscriber(Topic::PlantTiming).map_err(e)?,
            logs: [
                TopicLog::create(dir, Topic::Sensors).map_err(io)?,
                TopicLog::create(dir, Topic::Actuation).map_err(io)?,
                TopicLog::create(dir, Topic::PlanRequest).map_err(io)?,
                TopicLog::create(dir, Topic::Path).map_err(io)?,
                TopicLog::create(dir, Topic::ControllerState).map_err(io)?,
                TopicLog::create(dir, Topic::Truth).map_err(io)?,
            ],
            rec: RunRecord::default(),
            can_bus: if can.has_socket() {
                None
            } else {
                Some(bus.publisher(Topic::CanBus).map_err(e)?)
            },
            can,
            can_seq: 0,
            finished: false,
            frame: Box::default(),
            path: Box::default(),
            request: Box::default(),
            state: Box::default(),
            truth_msg: Box::default(),
        })
    }

    /// Drains every queue once; returns how many messages were taken.
    fn drain(&mut self) -> Result<usize, String> {
        let gone = |_| "a service went away".to_string();
        let io = |e: std::io::Error| format!("log write failed: {e}");
        let mut n = 0;
        while self.sensors.recv_into(&mut self.frame).map_err(gone)? {
            self.logs[0].write(&*self.frame).map_err(io)?;
            n += 1;
        }
        while let Some(a) = self.actuation.try_recv().map_err(gone)? {
            self.logs[1].write(&a).map_err(io)?;
            self.rec.actuations += 1;
            self.rec.max_brake_demand = self.rec.max_brake_demand.max(a.brake_demand_mps2);
            // The CAN sender: encode, SocketCAN when there is an interface, candump log,
            // and the virtual bus otherwise.
            let t = a.header.sim_time_ns;
            let (frames, _) = self.can.send(t, &a).map_err(io)?;
            if let Some(vb) = &self.can_bus {
                for frame in frames {
                    let msg = CanBusFrame {
                        header: ipc_types::Header::new(
                            ipc_types::Source::Launcher,
                            self.can_seq,
                            t,
                        ),
                        t_ns: t,
                        frame,
                    };
                    self.can_seq += 1;
                    vb.send(&msg)
                        .map_err(|_| "virtual CAN bus send failed".to_string())?;
                }
            }
            self.rec.can_frames = self.can.stats().frames;
            n += 1;
        }
        while self.requests.recv_into(&mut self.request).map_err(gone)? {
            self.logs[2].write(&*self.request).map_err(io)?;
            self.rec.on_request(&self.request);
            n += 1;
        }
        while self.paths.recv_into(&mut self.path).map_err(gone)? {
            self.logs[3].write(&*self.path).map_err(io)?;
            self.rec.on_path(&self.path);
            n += 1;
        }
        while self.states.recv_into(&mut self.state).map_err(gone)? {
            self.logs[4].write(&*self.state).map_err(io)?;
            self.rec.on_state(&self.state);
            n += 1;
        }
        while self.truth.recv_into(&mut self.truth_msg).map_err(gone)? {
            self.logs[5].write(&*self.truth_msg).map_err(io)?;
            self.rec.on_truth(&self.truth_msg);
            if self.truth_msg.outcome != Outcome::Running {
                self.finished = true;
            }
            n += 1;
        }
        while let Some(t) = self.ctl_timing.try_recv().map_err(gone)? {
            self.rec.on_timing(&t);
            n += 1;
        }
        while let Some(t) = self.plan_timing.try_recv().map_err(gone)? {
            self.rec.on_planner_timing(&t);
            n += 1;
        }
        while let Some(t) = self.plant_timing.try_recv().map_err(gone)? {
            self.rec.on_plant_timing(&t);
            n += 1;
        }
        Ok(n)
    }

    fn flush(&mut self) {
        for l in &mut self.logs {
            l.flush();
        }
    }
}

struct Proc {
    name: &'static str,
    child: Child,
    status: Option<ExitStatus>,
}

fn spawn(
    name: &'static str,
    scenario: &Path,
    run_id: &str,
    dir: &Path,
    extra: &[String],
) -> Result<Proc, String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot locate truck-sim: {e}"))?;
    let bin = exe.with_file_name(name);
    if !bin.exists() {
        return Err(format!(
            "{} not found next to truck-sim: build the whole workspace (cargo build --release)",
            bin.display()
        ));
    }
    let stderr = File::create(dir.join(format!("{name}.stderr.log")))
        .map_err(|e| format!("cannot create {name}.stderr.log: {e}"))?;
    let mut cmd = Command::new(&bin);
    cmd.arg(scenario)
        .arg("--run-id")
        .arg(run_id)
        .arg("--recorder")
        .args(extra)
        .stdin(Stdio::null())
        // Its start line and summary (stdout) go into the same log as its stderr.
        .stdout(
            stderr
                .try_clone()
                .map_err(|e| format!("cannot share {name}.stderr.log: {e}"))?,
        )
        .stderr(stderr);
    // Own process group: Ctrl-C reaches truck-sim only, which then stops the children in order.
    std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
    let child = cmd
        .spawn()
        .map_err(|e| format!("cannot start {}: {e}", bin.display()))?;
    Ok(Proc {
        name,
        child,
        status: None,
    })
}

fn signal(p: &Proc, sig: i32) {
    if p.status.is_none() {
        // SAFETY: plain kill(2) on our own child.
        unsafe {
            libc::kill(p.child.id() as i32, sig);
        }
    }
}

fn poll(procs: &mut [Proc]) {
    for p in procs.iter_mut() {
        if p.status.is_none() {
            if let Ok(Some(s)) = p.child.try_wait() {
                p.status = Some(s);
            }
        }
    }
}

fn stderr_tail(dir: &Path, name: &str) -> String {
    let text = std::fs::read_to_string(dir.join(format!("{name}.stderr.log"))).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(3)..].join(" | ")
}

fn run(args: &Args) -> i32 {
    let unknown = args.unknown(&[
        "out",
        "realtime",
        "seed",
        "method",
        "controller",
        "can",
        "actuation",
        "help",
    ]);
    if !unknown.is_empty() {
        die(&format!(
            "unknown options {unknown:?}; see truck-sim --help"
        ));
    }
    let path = scenario_arg(args);
    let mut loaded = match load(&path) {
        Ok(l) => l,
        Err(e) => {
            eprint!("{e}");
            die(&format!("{} is not a valid scenario", path.display()));
        }
    };
    let mut extra = Vec::new();
    if let Some(s) = args.value("seed") {
        loaded.scenario.seed = s
            .parse()
            .unwrap_or_else(|_| die(&format!("--seed {s}: expected a whole number")));
        extra.push("--seed".to_string());
        extra.push(s.to_string());
    }
    // The controller alone takes the method.
    let mut controller_extra = Vec::new();
    if let Some(m) = args.value("method") {
        loaded.params.controller.moving_obstacle_method = m
            .parse()
            .unwrap_or_else(|e| die(&format!("--method {m}: {e}")));
        controller_extra.push("--method".to_string());
        controller_extra.push(m.to_string());
    }
    if let Some(k) = args.value("controller") {
        loaded.params.controller.kind = k
            .parse()
            .unwrap_or_else(|e| die(&format!("--controller {k}: {e}")));
        controller_extra.push("--controller".to_string());
        controller_extra.push(k.to_string());
    }
    let realtime = args.flag("realtime");
    if realtime {
        extra.push("--realtime".into());
    }
    let iface: Option<String> = match args.value("can") {
        Some(i) => {
            if !plant_sim::can_io::interface_exists(i) {
                die(&format!("--can {i}: no such network interface (create one with: ip link add dev {i} type vcan && ip link set up {i})"));
            }
            Some(i.to_string())
        }
        None if plant_sim::can_io::interface_exists("vcan0") => Some("vcan0".into()),
        None => None,
    };
    match args.value("actuation") {
        None | Some("iceoryx2") => {}
        Some("can") => {
            extra.push("--actuation".into());
            extra.push("can".into());
            if let Some(i) = &iface {
                extra.push("--can".into());
                extra.push(i.clone());
            }
        }
        Some(other) => die(&format!("--actuation {other}: expected iceoryx2 or can")),
    }
    let dir = args
        .value("out")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("runs").join(&loaded.scenario.name));
    let log_dir = dir.join("log");
    if let Err(e) = std::fs::create_dir_all(&log_dir) {
        die(&format!("cannot create {}: {e}", log_dir.display()));
    }
    let run_id = format!(
        "{}-{}",
        std::process::id(),
        process::monotonic_ns() % 1_000_000_000
    );
    process::install_termination_handler();
    let bus = Bus::new(&run_id, "truck-sim").unwrap_or_else(|e| die(&e.to_string()));
    let can = CanOutput::new(iface.as_deref(), Some(&dir.join("can.log")))
        .unwrap_or_else(|e| die(&format!("CAN output: {e}")));
    let mut recorder = Recorder::new(&bus, &log_dir, can).unwrap_or_else(|e| die(&e));

    let mut procs = Vec::new();
    for name in ["planner", "controller", "plant-sim"] {
        // Only the plant has noise; the seed goes to it alone.
        let mut args: Vec<String> = if name == "plant-sim" {
            extra.clone()
        } else {
            extra
                .iter()
                .filter(|a| *a == "--realtime")
                .cloned()
                .collect()
        };
        if name == "controller" {
            args.extend(controller_extra.iter().cloned());
        }
        match spawn(name, &path, &run_id, &dir, &args) {
            Ok(p) => procs.push(p),
            Err(e) => {
                for p in &procs {
                    signal(p, libc::SIGKILL);
                }
                die(&e);
            }
        }
    }
    let tty = std::io::stderr().is_terminal();
    let t0 = Instant::now();
    let mut last_progress = Instant::now();
    let mut abort: Option<String> = None;
    let goal = loaded.scenario.goal;
    loop {
        let n = match recorder.drain() {
            Ok(n) => n,
            Err(e) => {
                abort = Some(e);
                break;
            }
        };
        if recorder.finished {
            break;
        }
        if process::terminate_requested() {
            abort = Some("interrupted (Ctrl-C / SIGTERM)".into());
            break;
        }
        poll(&mut procs);
        if let Some(p) = procs.iter().find(|p| p.status.is_some()) {
            // One more drain: the final truth may already be queued.
            if recorder.drain().is_ok() && recorder.finished {
                break;
            }
            abort = Some(format!(
                "{} exited ({}) before the run ended: {}",
                p.name,
                p.status.expect("checked"),
                stderr_tail(&dir, p.name)
            ));
            break;
        }
        if last_progress.elapsed() > Duration::from_secs(1) {
            last_progress = Instant::now();
            if let Some(t) = recorder.rec.truth.last() {
                let line = format!(
                    "  t = {:6.1} s sim ({:4.1}x real time) | x {:6.1} y {:6.1} v {:4.1} m/s | {:5.1} m to goal | paths {}",
                    t.t,
                    t.t / t0.elapsed().as_secs_f64(),
                    t.x,
                    t.y,
                    t.v,
                    (t.x - goal.x).hypot(t.y - goal.y),
                    recorder.rec.answers[0]
                );
                if tty {
                    eprint!("\r{line}");
                } else {
                    eprintln!("{line}");
                }
            }
        }
        if n == 0 {
            std::thread::sleep(Duration::from_micros(200));
        }
    }
    if tty {
        eprintln!();
    }

    // Stop everything within 2 s: the plant and controller end by themselves after the last
    // frame; the planner (and anything left on an abort) gets SIGTERM, then SIGKILL.
    let stop_t0 = Instant::now();
    for p in &procs {
        if abort.is_some() || p.name == "planner" {
            signal(p, libc::SIGTERM);
        }
    }
    while stop_t0.elapsed() < Duration::from_millis(1500) {
        let _ = recorder.drain();
        poll(&mut procs);
        if procs.iter().all(|p| p.status.is_some()) {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    for p in procs.iter_mut() {
        if p.status.is_none() {
            signal(p, libc::SIGKILL);
            p.status = p.child.wait().ok();
        }
    }
    let _ = recorder.drain();
    recorder.flush();

    let report = eval::build_report(&loaded, &recorder.rec, realtime, abort.clone());
    let json = serde_json::to_string_pretty(&report).expect("report serializes");
    let write = |name: &str, text: &str| {
        if let Err(e) = std::fs::write(dir.join(name), text) {
            eprintln!("truck-sim: cannot write {}: {e}", dir.join(name).display());
        }
    };
    write("report.json", &(json + "\n"));
    write(
        "trajectory.svg",
        &eval::trajectory_svg(&loaded, &recorder.rec),
    );
    // A closed pipe (| head) must not turn a finished run into a panic.
    let mut stdout = std::io::stdout();
    let _ = write!(stdout, "{}", eval::summary(&report));
    let _ = writeln!(
        stdout,
        "  wrote {}/report.json, trajectory.svg, can.log, log/",
        dir.display()
    );
    if abort.is_some() {
        1
    } else {
        0
    }
}
