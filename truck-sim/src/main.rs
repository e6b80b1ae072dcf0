//! `truck-sim`: runs a scenario end to end across three OS processes (plant-sim, controller,
//! planner), records every message, and writes the report; or checks a scenario.
//!
//! This crate is the evaluation side: it may read the truth, and it depends on both the
//! controller and the plant libraries, which never depend on each other.

use config::Loaded;
use ipc_types::bus::{Bus, Inbox, Outbox, Topic};
use ipc_types::can::CanBusFrame;
use ipc_types::process;
use ipc_types::{
    Actuation, ControllerState, ControllerTiming, Outcome, PathMsg, PlanRequest, PlannerTiming,
    PlantTiming, SensorFrame, Truth,
};
use plant_sim::can_io::CanOutput;
mod campaign;
mod cli;
mod eval;
mod generate;
mod live;
mod mcap_out;
mod plots;
mod replay;
mod runlog;

use clap::{CommandFactory, Parser};
use cli::{ActuationFrom, CheckArgs, PlanArgs, RunArgs};
use eval::RunRecord;
use mcap_out::Stamp;
use serde::Serialize;
use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

fn main() {
    // No arguments at all: the help, as before the parser was clap's (exit 0).
    if std::env::args_os().len() <= 1 {
        let _ = cli::Cli::command().print_long_help();
        return;
    }
    let command = cli::Cli::parse().command;
    if matches!(
        command,
        cli::Command::Check(_)
            | cli::Command::Plan(_)
            | cli::Command::Generate(_)
            | cli::Command::Replay(_)
    ) {
        // Commands that only print (no child processes, no sockets) end quietly when their
        // reader goes away (`truck-sim replay DIR | head`), as other Unix tools do, instead of
        // panicking on the broken pipe (Rust ignores SIGPIPE by default).
        // SAFETY: setting a signal's disposition to its default before any thread starts.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        }
    }
    let code = match command {
        cli::Command::Check(a) => check(&a),
        cli::Command::Run(a) => run(&a),
        cli::Command::Plan(a) => plan(&a),
        cli::Command::Generate(a) => generate::command(&a),
        cli::Command::Campaign(a) => campaign::command(&a),
        cli::Command::Replay(a) => replay::command(&a),
    };
    std::process::exit(code);
}

fn die(msg: &str) -> ! {
    eprintln!("truck-sim: {msg}");
    std::process::exit(2);
}

fn load(path: &Path) -> Result<Loaded, String> {
    config::load_scenario(path).map_err(|e| e.to_string())
}

fn check(args: &CheckArgs) -> i32 {
    let path = &args.scenario;
    match load(path) {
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

fn plan(args: &PlanArgs) -> i32 {
    let path = &args.scenario;
    let loaded = match load(path) {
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
    if let Some(file) = &args.json {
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
            die(&format!("cannot write {}: {e}", file.display()));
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
    /// The wall-clock timings (`wall/`): controller, planner, plant-sim.
    wall_logs: [TopicLog; 3],
    /// Realtime: the wall-clock receipt time of every message (`wall/receipt_ns.bin`).
    receipts: Option<BufWriter<File>>,
    rec: RunRecord,
    can: CanOutput,
    can_bus: Option<Outbox<CanBusFrame>>,
    can_seq: u64,
    finished: bool,
    /// `--foxglove`: the live server, handed a copy of every message taken.
    live: Option<live::Live>,
    // Scratch slots for the big messages.
    frame: Box<SensorFrame>,
    path: Box<PathMsg>,
    request: Box<PlanRequest>,
    state: Box<ControllerState>,
    truth_msg: Box<Truth>,
}

impl Recorder {
    fn new(
        bus: &Bus,
        run_dir: &Path,
        can: CanOutput,
        realtime: bool,
        live: Option<live::Live>,
    ) -> Result<Self, String> {
        let e = |e: ipc_types::bus::BusError| e.to_string();
        let dir = &run_dir.join("log");
        let wall = &run_dir.join(runlog::WALL_DIR);
        let io = |e: std::io::Error| format!("cannot write logs in {}: {e}", run_dir.display());
        std::fs::create_dir_all(dir).map_err(io)?;
        std::fs::create_dir_all(wall).map_err(io)?;
        // A realtime run's receipt times; a lockstep run leaves none (its log time is sim time).
        let receipt_path = wall.join(runlog::RECEIPT_FILE);
        let receipts = if realtime {
            Some(BufWriter::new(File::create(&receipt_path).map_err(io)?))
        } else {
            let _ = std::fs::remove_file(&receipt_path);
            None
        };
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
            wall_logs: [
                TopicLog::create(wall, Topic::ControllerTiming).map_err(io)?,
                TopicLog::create(wall, Topic::PlannerTiming).map_err(io)?,
                TopicLog::create(wall, Topic::PlantTiming).map_err(io)?,
            ],
            receipts,
            rec: RunRecord::default(),
            can_bus: if can.has_socket() {
                None
            } else {
                Some(bus.publisher(Topic::CanBus).map_err(e)?)
            },
            can,
            can_seq: 0,
            finished: false,
            live,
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
            let wall = self.receipt(Topic::Sensors).map_err(io)?;
            if let Some(l) = &mut self.live {
                let st = stamp(wall, self.frame.header.sim_time_ns);
                l.send(st, live::Msg::Sensors(Box::new(*self.frame)));
            }
            n += 1;
        }
        while let Some(a) = self.actuation.try_recv().map_err(gone)? {
            self.logs[1].write(&a).map_err(io)?;
            let wall = self.receipt(Topic::Actuation).map_err(io)?;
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
            if let Some(l) = &mut self.live {
                l.send(stamp(wall, t), live::Msg::Actuation(a, frames));
            }
            n += 1;
        }
        while self.requests.recv_into(&mut self.request).map_err(gone)? {
            self.logs[2].write(&*self.request).map_err(io)?;
            let wall = self.receipt(Topic::PlanRequest).map_err(io)?;
            if let Some(l) = &mut self.live {
                let st = stamp(wall, self.request.header.sim_time_ns);
                l.send(st, live::Msg::PlanRequest(Box::new(*self.request)));
            }
            self.rec.on_request(&self.request);
            n += 1;
        }
        while self.paths.recv_into(&mut self.path).map_err(gone)? {
            self.logs[3].write(&*self.path).map_err(io)?;
            let wall = self.receipt(Topic::Path).map_err(io)?;
            if let Some(l) = &mut self.live {
                let st = stamp(wall, self.path.header.sim_time_ns);
                l.send(st, live::Msg::Path(Box::new(*self.path)));
            }
            self.rec.on_path(&self.path);
            n += 1;
        }
        while self.states.recv_into(&mut self.state).map_err(gone)? {
            self.logs[4].write(&*self.state).map_err(io)?;
            let wall = self.receipt(Topic::ControllerState).map_err(io)?;
            if let Some(l) = &mut self.live {
                let st = stamp(wall, self.state.header.sim_time_ns);
                l.send(st, live::Msg::ControllerState(Box::new(*self.state)));
            }
            self.rec.on_state(&self.state);
            n += 1;
        }
        while self.truth.recv_into(&mut self.truth_msg).map_err(gone)? {
            self.logs[5].write(&*self.truth_msg).map_err(io)?;
            let wall = self.receipt(Topic::Truth).map_err(io)?;
            if let Some(l) = &mut self.live {
                let st = stamp(wall, self.truth_msg.header.sim_time_ns);
                l.send(st, live::Msg::Truth(Box::new(*self.truth_msg)));
            }
            self.rec.on_truth(&self.truth_msg);
            if self.truth_msg.outcome != Outcome::Running {
                self.finished = true;
            }
            n += 1;
        }
        while let Some(t) = self.ctl_timing.try_recv().map_err(gone)? {
            self.wall_logs[0].write(&t).map_err(io)?;
            let wall = self.receipt(Topic::ControllerTiming).map_err(io)?;
            if let Some(l) = &mut self.live {
                l.send(
                    stamp(wall, t.header.sim_time_ns),
                    live::Msg::ControllerTiming(t),
                );
            }
            self.rec.on_timing(&t);
            n += 1;
        }
        while let Some(t) = self.plan_timing.try_recv().map_err(gone)? {
            self.wall_logs[1].write(&t).map_err(io)?;
            let wall = self.receipt(Topic::PlannerTiming).map_err(io)?;
            if let Some(l) = &mut self.live {
                l.send(
                    stamp(wall, t.header.sim_time_ns),
                    live::Msg::PlannerTiming(t),
                );
            }
            self.rec.on_planner_timing(&t);
            n += 1;
        }
        while let Some(t) = self.plant_timing.try_recv().map_err(gone)? {
            self.wall_logs[2].write(&t).map_err(io)?;
            let wall = self.receipt(Topic::PlantTiming).map_err(io)?;
            if let Some(l) = &mut self.live {
                l.send(stamp(wall, t.header.sim_time_ns), live::Msg::PlantTiming(t));
            }
            self.rec.on_plant_timing(&t);
            n += 1;
        }
        Ok(n)
    }

    /// Realtime: notes the wall-clock time the message of `topic` was taken (the log time of
    /// `run.mcap`) and returns it; `None` in lockstep.
    fn receipt(&mut self, topic: Topic) -> std::io::Result<Option<u64>> {
        if let Some(w) = &mut self.receipts {
            let ns = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_nanos() as u64)
                .unwrap_or(0);
            w.write_all(&[runlog::receipt_index(topic)])?;
            w.write_all(&ns.to_le_bytes())?;
            return Ok(Some(ns));
        }
        Ok(None)
    }

    fn flush(&mut self) {
        for l in self.logs.iter_mut().chain(self.wall_logs.iter_mut()) {
            l.flush();
        }
        if let Some(w) = &mut self.receipts {
            let _ = w.flush();
        }
    }
}

/// A message's log and publish time, as `run.mcap` gives it: the wall-clock receipt `wall`
/// (realtime) or the sim time `sim_ns` (lockstep).
fn stamp(wall: Option<u64>, sim_ns: u64) -> Stamp {
    Stamp {
        log: wall.unwrap_or(sim_ns),
        publish: sim_ns,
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

fn run(args: &RunArgs) -> i32 {
    let path = &args.scenario;
    let mut loaded = match load(path) {
        Ok(l) => l,
        Err(e) => {
            eprint!("{e}");
            die(&format!("{} is not a valid scenario", path.display()));
        }
    };
    let mut extra = Vec::new();
    if let Some(s) = args.seed {
        loaded.scenario.seed = s;
        extra.push("--seed".to_string());
        extra.push(s.to_string());
    }
    // The controller alone takes the method.
    let mut controller_extra = Vec::new();
    if let Some(m) = args.method {
        loaded.params.controller.moving_obstacle_method = m;
        controller_extra.push("--method".to_string());
        controller_extra.push(m.as_str().to_string());
    }
    if let Some(k) = args.controller {
        loaded.params.controller.kind = k;
        controller_extra.push("--controller".to_string());
        controller_extra.push(k.as_str().to_string());
    }
    let realtime = args.realtime;
    if realtime {
        extra.push("--realtime".into());
    }
    let iface: Option<String> = match &args.can {
        Some(i) => {
            if !plant_sim::can_io::interface_exists(i) {
                die(&format!("--can {i}: no such network interface (create one with: ip link add dev {i} type vcan && ip link set up {i})"));
            }
            Some(i.clone())
        }
        None if plant_sim::can_io::interface_exists("vcan0") => Some("vcan0".into()),
        None => None,
    };
    if args.actuation == ActuationFrom::Can {
        extra.push("--actuation".into());
        extra.push("can".into());
        if let Some(i) = &iface {
            extra.push("--can".into());
            extra.push(i.clone());
        }
    }
    // A controller pinned to a CPU (`[controller.realtime] cpu`) gets it to itself: this
    // process (the recorder; set before any of its threads start, they inherit it) and the
    // plant-sim and planner it starts stay on the others. Waking
    // at the plant's phase on a CPU that plant-sim and the recorder also use added 5-15 µs to
    // the controller's median wake-up latency against cyclictest's on the same CPU (session 16).
    let rt_cpu = loaded.params.controller.realtime.cpu;
    if realtime && rt_cpu >= 0 {
        match process::keep_off_cpu(rt_cpu as usize) {
            Ok(left) => eprintln!(
                "realtime: the controller has CPU {rt_cpu} to itself; truck-sim, plant-sim and the planner run on CPUs {left:?}"
            ),
            Err(e) => eprintln!(
                "realtime: warning: cannot keep the other processes off CPU {rt_cpu}: {e}"
            ),
        }
    }
    // Before anything else starts: an address that cannot be bound ends it here.
    let live = args.foxglove.as_deref().map(|addr| {
        let l = live::Live::start(addr, &loaded, realtime).unwrap_or_else(|e| die(&e));
        eprintln!(
            "foxglove: serving {} channels on ws://{}",
            mcap_out::CHANNEL_COUNT,
            l.addr()
        );
        l
    });
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&loaded.scenario.name));
    let log_dir = dir.join("log");
    if let Err(e) = std::fs::create_dir_all(&log_dir) {
        die(&format!("cannot create {}: {e}", log_dir.display()));
    }
    // The scenario beside its logs, for `truck-sim replay` (overrides of the command line are
    // in report.json).
    let kept = dir.join("scenario.toml");
    let same = |a: &Path, b: &Path| matches!((a.canonicalize(), b.canonicalize()), (Ok(x), Ok(y)) if x == y);
    if !same(path, &kept) {
        if let Err(e) = std::fs::copy(path, &kept) {
            die(&format!(
                "cannot copy the scenario into {}: {e}",
                dir.display()
            ));
        }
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
    let mut recorder = Recorder::new(&bus, &dir, can, realtime, live).unwrap_or_else(|e| die(&e));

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
        match spawn(name, path, &run_id, &dir, &args) {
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
    let live_stats = recorder.live.take().map(live::Live::finish);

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
    // run.mcap and plots.svg from the logs just written, as `truck-sim replay` does; the
    // controller's loop has ended, so none of it is on the hot path.
    let views = if args.no_views {
        String::new()
    } else {
        replay::write_views(&dir, &loaded)
    };
    // A closed pipe (| head) must not turn a finished run into a panic.
    let mut stdout = std::io::stdout();
    let _ = write!(stdout, "{}", eval::summary(&report));
    let _ = writeln!(
        stdout,
        "  wrote {}/report.json, trajectory.svg, {}can.log, log/, wall/",
        dir.display(),
        views
    );
    if let Some(s) = live_stats {
        let _ = writeln!(
            stdout,
            "  foxglove: {} client{}, {} messages sent, {} dropped ({} by the recorder's queue, {} for clients reading too slowly)",
            s.clients,
            if s.clients == 1 { "" } else { "s" },
            s.sent,
            s.queue_drops + s.client_drops,
            s.queue_drops,
            s.client_drops
        );
    }
    if abort.is_some() {
        1
    } else {
        0
    }
}
