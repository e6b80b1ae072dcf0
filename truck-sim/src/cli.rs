//! The command line of `truck-sim`: one clap parser with a subcommand each for `run`, `plan`,
//! `check`, `generate`, `campaign` (with `campaign merge`) and `replay`, their options, the generated
//! `--help` and the exit codes it documents. Checks that span several options (`--generate`
//! with `--seed`, `--shard K/N`, ...) stay with the commands; they exit 2 like the parser.

use clap::{Args, Parser, Subcommand, ValueEnum};
use config::{ControllerKind, MovingObstacleMethod};
use std::path::PathBuf;

/// Hierarchical MPC truck: run a scenario, check a scenario, generate scenario fields, run a
/// campaign of them.
#[derive(Parser)]
#[command(
    name = "truck-sim",
    verbatim_doc_comment,
    disable_help_subcommand = true,
    after_help = "\
Exit codes (each command's --help gives its own):
  0  done: a run or campaign completed (whatever its outcomes), a path found, a scenario
     valid, every field written, a run replayed
  1  a run or campaign aborted, no collision-free path, an invalid scenario (check), a
     field or a replayed file not written
  2  bad arguments, or a run that could not start"
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Subcommand)]
pub enum Command {
    /// Runs a scenario end to end: three processes, a recorder, a report
    ///
    /// Launches plant-sim, controller and planner as three OS processes (lockstep by default:
    /// deterministic, faster than real time), runs the scenario to its end, prints a summary
    /// and writes DIR/report.json, DIR/trajectory.svg, DIR/plots.svg (signals against sim
    /// time), DIR/run.mcap (every topic, for Foxglove and PlotJuggler), DIR/log/*.bin (every
    /// message, postcard, length-prefixed), DIR/wall/*.bin (the wall-clock timings),
    /// DIR/can.log (candump format: every CAN frame sent), DIR/scenario.toml (a copy) and each
    /// process's stderr in DIR/*.stderr.log. --foxglove serves run.mcap's channels live.
    #[command(
        verbatim_doc_comment,
        after_help = "\
Exit codes:
  0  the run completed (whatever its outcome)
  1  it was aborted (Ctrl-C or a process died)
  2  it could not start (bad arguments or scenario, no such --can interface, a binary
     missing, a --foxglove ADDR that cannot be bound, ...)"
    )]
    Run(RunArgs),
    /// Runs the high-level planner once, offline
    ///
    /// Runs the high-level planner once with every static obstacle of the scenario
    /// known; prints length, duration, objective, solve time and minimum clearance; --json
    /// writes the path.
    #[command(
        verbatim_doc_comment,
        after_help = "\
Exit codes:
  0  a collision-free path was found
  1  none was
  2  bad arguments, an invalid scenario, a planner set-up error, or --json not writable"
    )]
    Plan(PlanArgs),
    /// Validates a scenario and the parameters it pulls in; lists every problem
    #[command(after_help = "\
Exit codes:
  0  the scenario is valid
  1  it is not (every problem listed on stderr)
  2  bad arguments")]
    Check(CheckArgs),
    /// Generates N random obstacle fields, each labelled feasible or not
    ///
    /// Writes N random scenario files OUTDIR/gen_<S>_<index>.toml (the distributions of the
    /// README, "Generated fields"; --moving adds one to three moving obstacles) and
    /// OUTDIR/fields.json, which labels each field feasible or infeasible by the planner's own
    /// hybrid A* search over every static obstacle (with the reason). The same N and S always
    /// give the same files.
    #[command(
        verbatim_doc_comment,
        after_help = "\
Exit codes:
  0  every file was written
  1  a file could not be written
  2  bad arguments"
    )]
    Generate(GenerateArgs),
    /// Runs every scenario of a folder (or N generated fields), J at a time
    ///
    /// Runs every *.toml of DIR (sorted by file name; or N fields generated into OUT/fields
    /// first) as `truck-sim run FILE --controller C` child processes, J at a time (default:
    /// the number of cores), with a progress line on stderr. Writes OUT/campaign.json
    /// (outcomes, by feasible/infeasible field, collisions and at-fault collisions, clearance
    /// and timing percentiles, fields per minute, one row per run) and keeps the whole output of
    /// every run that did not reach its goal in OUT/failures/<name>/ with its scenario.toml
    /// and the command that re-runs it; prints a summary table. --shard K/N runs the K-th of N
    /// contiguous equal slices of the sorted list (1-based: a batch scheduler's array job);
    /// `campaign merge` combines shards' campaign.json files into OUT/campaign.json. Ctrl-C
    /// stops the runs and writes what finished.
    #[command(
        verbatim_doc_comment,
        after_help = "\
Exit codes:
  0  every run completed (whatever its outcome)
  1  a run was aborted, the campaign interrupted, or the fields could not be generated
  2  bad usage, DIR unreadable or without scenarios, or OUT not creatable"
    )]
    Campaign(CampaignArgs),
    /// Rebuilds run.mcap and plots.svg of a past run from its logs
    ///
    /// Reads DIR/log/*.bin, DIR/wall/*.bin and DIR/can.log of a finished run and writes
    /// DIR/run.mcap and DIR/plots.svg anew, as `run` writes them; the scenario is
    /// DIR/scenario.toml (kept by `run`) unless --scenario names it (runs recorded before it
    /// was kept), with the seed and controller of DIR/report.json. A run without wall/ (recorded
    /// before the timings were kept) gets empty timing channels and no tick-time curve.
    #[command(
        verbatim_doc_comment,
        after_help = "\
Exit codes:
  0  both files were written
  1  one could not be written (a log unreadable or truncated, DIR not writable)
  2  bad arguments: DIR is not a run directory (no log/), or the scenario is missing or
     invalid"
    )]
    Replay(ReplayArgs),
}

/// `truck-sim replay`.
#[derive(Args)]
pub struct ReplayArgs {
    /// The run directory (holds log/)
    #[arg(value_name = "DIR")]
    pub dir: PathBuf,
    /// The run's scenario [default: DIR/scenario.toml]
    #[arg(long, value_name = "SCENARIO.toml")]
    pub scenario: Option<PathBuf>,
}

/// Where the plant takes its commands from (`run --actuation`).
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ActuationFrom {
    /// The iceoryx2 actuation service
    Iceoryx2,
    /// The CAN frames, through the plant's ECU model
    Can,
}

/// `truck-sim run`.
#[derive(Args)]
pub struct RunArgs {
    /// The scenario
    #[arg(value_name = "SCENARIO.toml")]
    pub scenario: PathBuf,
    /// Output folder [default: runs/<scenario name>/]
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Wall-clock mode (SCHED_FIFO/mlockall when permitted, warnings when not)
    #[arg(long)]
    pub realtime: bool,
    /// Override the scenario's seed
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,
    /// Override [controller] moving_obstacle_method: 1, 2, 3, 4 or auto
    #[arg(long, value_name = "M")]
    pub method: Option<MovingObstacleMethod>,
    /// Override [controller] kind: mpc (the low-level MPC) or pure_pursuit
    #[arg(long, value_name = "K")]
    pub controller: Option<ControllerKind>,
    /// Also send the CAN frames on this SocketCAN interface [default: vcan0 if it exists]
    ///
    /// Without an interface the frames travel on an iceoryx2 virtual bus.
    #[arg(long, value_name = "IFACE", verbatim_doc_comment)]
    pub can: Option<String>,
    /// Where the plant takes its commands from
    ///
    /// can: the plant takes its commands from the CAN frames (through its ECU model: counter
    /// and checksum checks, controlled stop after three silent periods) instead of the
    /// iceoryx2 actuation service.
    #[arg(
        long,
        value_enum,
        value_name = "FROM",
        default_value = "iceoryx2",
        verbatim_doc_comment
    )]
    pub actuation: ActuationFrom,
    /// Serve the run's channels live to Foxglove on ADDR [default: 127.0.0.1:8765]
    ///
    /// The channels of run.mcap (same topics, schemas and messages, same log time) over the
    /// Foxglove WebSocket protocol: open ws://ADDR in Foxglove Studio (Open connection, Foxglove
    /// WebSocket) to watch a --realtime run. The server runs in truck-sim beside the recorder
    /// and never waits for a client: a client that reads too slowly loses messages (counted
    /// in the run's last lines). Without ADDR, --foxglove must not stand right before
    /// SCENARIO.toml (it would take it for ADDR). An ADDR that cannot be bound (in use, not
    /// local) stops the run before it starts (exit 2).
    #[arg(
        long,
        value_name = "ADDR",
        num_args = 0..=1,
        default_missing_value = crate::live::DEFAULT_ADDR,
        verbatim_doc_comment
    )]
    pub foxglove: Option<String>,
    /// Do not write run.mcap and plots.svg (`truck-sim replay DIR` writes them later)
    ///
    /// The campaign runs each field with it and writes both only for the runs it keeps
    /// (writing them adds about a quarter to a lockstep run's CPU time).
    #[arg(long, verbatim_doc_comment)]
    pub no_views: bool,
}

/// `truck-sim plan`.
#[derive(Args)]
pub struct PlanArgs {
    /// The scenario
    #[arg(value_name = "SCENARIO.toml")]
    pub scenario: PathBuf,
    /// Write the path (and the solve's figures) to FILE as JSON
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

/// `truck-sim check`.
#[derive(Args)]
pub struct CheckArgs {
    /// The scenario
    #[arg(value_name = "SCENARIO.toml")]
    pub scenario: PathBuf,
}

/// `truck-sim generate`.
#[derive(Args)]
pub struct GenerateArgs {
    /// The folder to write the fields into
    #[arg(value_name = "OUTDIR")]
    pub dir: PathBuf,
    /// How many fields
    #[arg(long, value_name = "N")]
    pub count: usize,
    /// The seed: the same N and S give the same files
    #[arg(long, value_name = "S")]
    pub seed: u64,
    /// Add one to three moving obstacles to each field
    #[arg(long)]
    pub moving: bool,
    /// Parallel workers [default: the number of cores]
    #[arg(long, value_name = "J")]
    pub jobs: Option<usize>,
}

/// `truck-sim campaign`.
#[derive(Args)]
#[command(args_conflicts_with_subcommands = true, disable_help_subcommand = true)]
pub struct CampaignArgs {
    /// `campaign merge`.
    #[command(subcommand)]
    pub merge: Option<CampaignCommand>,
    /// The folder of scenarios to run (or --generate N --seed S instead)
    #[arg(value_name = "DIR")]
    pub dir: Option<PathBuf>,
    /// Parallel runs [default: the number of cores]
    #[arg(long, value_name = "J")]
    pub jobs: Option<usize>,
    /// Run the K-th of N contiguous equal slices of the sorted list (1-based)
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// Output folder
    #[arg(long, value_name = "OUT", default_value = "runs/campaign")]
    pub out: PathBuf,
    /// The controller of every run: mpc or pure_pursuit
    #[arg(long, value_name = "K", default_value = "mpc")]
    pub controller: ControllerKind,
    /// Override [controller] moving_obstacle_method of every run: 1, 2, 3, 4 or auto
    #[arg(long, value_name = "M")]
    pub method: Option<MovingObstacleMethod>,
    /// Generate N fields with --seed S [--moving] into OUT/fields first, instead of DIR
    #[arg(long, value_name = "N")]
    pub generate: Option<usize>,
    /// The seed of --generate
    #[arg(long, value_name = "S")]
    pub seed: Option<u64>,
    /// --generate: add one to three moving obstacles to each field
    #[arg(long)]
    pub moving: bool,
}

/// The subcommand of `truck-sim campaign`.
#[derive(Subcommand)]
pub enum CampaignCommand {
    /// Combines shards' campaign.json files into OUT/campaign.json
    #[command(after_help = "\
Exit codes:
  0  merged, and every run of every shard completed (whatever its outcome)
  1  a run was aborted, a shard interrupted, or OUT/campaign.json not writable
  2  bad usage: a campaign.json unreadable or not one, shards of different set-ups, a
     scenario in two shards, OUT not creatable")]
    Merge(MergeArgs),
}

/// `truck-sim campaign merge`.
#[derive(Args)]
pub struct MergeArgs {
    /// The campaign output folders of the shards (each holds a campaign.json)
    #[arg(value_name = "OUT1", required = true)]
    pub inputs: Vec<String>,
    /// Output folder of the merged campaign.json
    #[arg(long, value_name = "OUT")]
    pub out: String,
}
