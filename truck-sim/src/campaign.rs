//! `truck-sim campaign`: runs every scenario of a folder as `truck-sim run` child processes, J at
//! a time, reads each run's report.json, keeps the output of the runs that did not reach their
//! goal, and writes `OUT/campaign.json` (contract in INTERFACES.md); `campaign merge`
//! (`campaign/merge.rs`) combines the campaign.json files of shards.
//!
//! The runner reads only what a run wrote: a report that is missing, unparsable or lacks a
//! field the campaign needs makes that run `aborted`, with the reason in its row; nothing is
//! defaulted to a good value.

use crate::cli::{CampaignArgs, CampaignCommand};
use crate::generate::{self, default_jobs};
use ipc_types::process;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::IsTerminal;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

mod merge;
use merge::merge;

/// The outcomes every campaign.json lists, in this order (others a run reports are added).
pub const OUTCOMES: [&str; 5] = ["goal_reached", "timeout", "collision", "no_path", "aborted"];

/// One run of a campaign (a row of `campaign.json`'s `rows`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Row {
    /// Scenario name (the file's `name`, else the file stem).
    pub scenario: String,
    /// File name in the campaign's folder.
    pub file: String,
    /// Outcome of the run; `aborted` when the run or its report was broken (see `note`).
    pub outcome: String,
    /// The generator's label from fields.json; None when the folder has no label for it.
    pub feasible: Option<bool>,
    /// The generator's reason for the label.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feasibility_reason: Option<String>,
    /// Sim time at the end [s].
    pub sim_time_s: Option<f64>,
    /// Smallest footprint clearance [m] (None: no obstacle in the run, or no report).
    pub min_clearance_m: Option<f64>,
    /// Collision events (None: no report).
    pub collisions: Option<u64>,
    /// Of those at fault (None: no report).
    pub collisions_at_fault: Option<u64>,
    /// The run's controller step p99 [µs].
    pub tick_us_p99: Option<f64>,
    /// The run's controller step max [µs].
    pub tick_us_max: Option<f64>,
    /// The run's largest planner solve [ms].
    pub planner_solve_ms_max: Option<f64>,
    /// Wall time of the run [s].
    pub wall_s: f64,
    /// What went wrong with the run or its report, when something did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// A failure entry of `campaign.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Failure {
    /// Scenario name.
    pub scenario: String,
    /// Outcome.
    pub outcome: String,
    /// The generator's label.
    pub feasible: Option<bool>,
    /// Folder with the run's whole output and `scenario.toml`.
    pub dir: String,
    /// The one command that re-runs it.
    pub rerun: String,
    /// What went wrong, for aborted runs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// `{"p1", "p50"}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ClearancePercentiles {
    /// 1st percentile over runs [m].
    pub p1: Option<f64>,
    /// Median over runs [m].
    pub p50: Option<f64>,
}

/// `{"p99", "max"}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TickPercentiles {
    /// 99th percentile over runs of each run's step p99 [µs].
    pub p99: Option<f64>,
    /// Largest step of any run [µs].
    pub max: Option<f64>,
}

/// `{"max"}`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SolveMax {
    /// Largest planner solve of any run [ms].
    pub max: Option<f64>,
}

/// `campaign.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CampaignJson {
    /// Runs that finished (rows).
    pub runs: usize,
    /// Controller kind of every run.
    pub controller: String,
    /// `--method` given to every run, if one was.
    pub method: Option<String>,
    /// Outcome counts over all runs.
    pub outcomes: BTreeMap<String, usize>,
    /// Outcome counts over the runs not labelled infeasible.
    pub outcomes_feasible: BTreeMap<String, usize>,
    /// Outcome counts over the runs labelled infeasible.
    pub outcomes_infeasible: BTreeMap<String, usize>,
    /// Collision events over all runs.
    pub collisions: u64,
    /// Of those at fault.
    pub collisions_at_fault: u64,
    /// Runs whose report gave no collision count (aborted runs without a report).
    pub collisions_unknown_runs: usize,
    /// Runs labelled infeasible by the generator (fields.json).
    pub infeasible_fields: usize,
    /// Runs not labelled infeasible.
    pub feasible_fields: usize,
    /// goal_reached / feasible_fields.
    pub goal_rate_feasible: Option<f64>,
    /// Smallest footprint clearance per run: percentiles over runs.
    pub min_clearance_m: ClearancePercentiles,
    /// Controller step times.
    pub tick_us: TickPercentiles,
    /// Planner solve times.
    pub planner_solve_ms: SolveMax,
    /// Runs per minute of wall time.
    pub fields_per_minute: f64,
    /// Wall time of the runs [s] (merged: summed over the shards).
    pub wall_s: f64,
    /// Parallel runs (merged: of the first shard).
    pub jobs: usize,
    /// Folder the scenarios came from.
    pub source: String,
    /// `K/N` when this is one shard.
    pub shard: Option<String>,
    /// Scenarios of the campaign (or shard) that were to run.
    pub planned: usize,
    /// True when Ctrl-C stopped the campaign before every run finished.
    pub interrupted: bool,
    /// Merged from these campaign folders.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub merged_from: Vec<String>,
    /// Every run that did not reach its goal.
    pub failures: Vec<Failure>,
    /// One row per run, sorted by file name.
    pub rows: Vec<Row>,
}

/// Nearest-rank percentile (the same rule as report.json's): index round(q (n − 1)) of the
/// sorted values.
fn percentile(v: &[f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let i = ((q * (s.len() - 1) as f64).round() as usize).min(s.len() - 1);
    Some(s[i])
}

fn counts() -> BTreeMap<String, usize> {
    OUTCOMES.iter().map(|o| (o.to_string(), 0)).collect()
}

/// Builds campaign.json from the rows (used by a campaign and by merge alike).
#[allow(clippy::too_many_arguments)]
fn summarise(
    mut rows: Vec<Row>,
    failures: Vec<Failure>,
    controller: &str,
    method: Option<String>,
    wall_s: f64,
    jobs: usize,
    source: String,
    shard: Option<String>,
    planned: usize,
    interrupted: bool,
) -> CampaignJson {
    rows.sort_by(|a, b| a.file.cmp(&b.file));
    let mut outcomes = counts();
    let mut feas = counts();
    let mut infeas = counts();
    let mut collisions = 0;
    let mut at_fault = 0;
    let mut unknown = 0;
    for r in &rows {
        *outcomes.entry(r.outcome.clone()).or_default() += 1;
        let side = if r.feasible == Some(false) {
            &mut infeas
        } else {
            &mut feas
        };
        *side.entry(r.outcome.clone()).or_default() += 1;
        match (r.collisions, r.collisions_at_fault) {
            (Some(c), Some(f)) => {
                collisions += c;
                at_fault += f;
            }
            _ => unknown += 1,
        }
    }
    let infeasible = rows.iter().filter(|r| r.feasible == Some(false)).count();
    let feasible = rows.len() - infeasible;
    let clear: Vec<f64> = rows.iter().filter_map(|r| r.min_clearance_m).collect();
    let p99: Vec<f64> = rows.iter().filter_map(|r| r.tick_us_p99).collect();
    let tmax: Vec<f64> = rows.iter().filter_map(|r| r.tick_us_max).collect();
    let smax: Vec<f64> = rows.iter().filter_map(|r| r.planner_solve_ms_max).collect();
    let mut failures = failures;
    failures.sort_by(|a, b| a.dir.cmp(&b.dir));
    CampaignJson {
        runs: rows.len(),
        controller: controller.to_string(),
        method,
        goal_rate_feasible: (feasible > 0)
            .then(|| feas.get("goal_reached").copied().unwrap_or(0) as f64 / feasible as f64),
        outcomes,
        outcomes_feasible: feas,
        outcomes_infeasible: infeas,
        collisions,
        collisions_at_fault: at_fault,
        collisions_unknown_runs: unknown,
        infeasible_fields: infeasible,
        feasible_fields: feasible,
        min_clearance_m: ClearancePercentiles {
            p1: percentile(&clear, 0.01),
            p50: percentile(&clear, 0.5),
        },
        tick_us: TickPercentiles {
            p99: percentile(&p99, 0.99),
            max: percentile(&tmax, 1.0),
        },
        planner_solve_ms: SolveMax {
            max: percentile(&smax, 1.0),
        },
        fields_per_minute: if wall_s > 0.0 {
            rows.len() as f64 * 60.0 / wall_s
        } else {
            0.0
        },
        wall_s,
        jobs,
        source,
        shard,
        planned,
        interrupted,
        merged_from: Vec::new(),
        failures,
        rows,
    }
}

/// The fields of report.json a campaign reads; an error names the first one missing.
fn read_report(path: &Path) -> Result<(String, Row), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("no report.json ({e})"))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| format!("report.json is not JSON ({e})"))?;
    let get = |p: &str| -> Result<&serde_json::Value, String> {
        let mut x = &v;
        for k in p.split('.') {
            x = x
                .get(k)
                .ok_or_else(|| format!("report.json has no field {p}"))?;
        }
        Ok(x)
    };
    let num = |p: &str| -> Result<f64, String> {
        get(p)?
            .as_f64()
            .ok_or_else(|| format!("report.json field {p} is not a number"))
    };
    let int = |p: &str| -> Result<u64, String> {
        get(p)?
            .as_u64()
            .ok_or_else(|| format!("report.json field {p} is not a whole number"))
    };
    let outcome = get("outcome")?
        .as_str()
        .ok_or("report.json field outcome is not a string")?
        .to_string();
    // serde_json writes an infinite clearance (no obstacle in the run) as null.
    let clearance = match get("min_clearance_m")? {
        serde_json::Value::Null => None,
        x => Some(
            x.as_f64()
                .ok_or("report.json field min_clearance_m is not a number")?,
        ),
    };
    let row = Row {
        scenario: get("scenario")?
            .as_str()
            .ok_or("report.json field scenario is not a string")?
            .to_string(),
        file: String::new(),
        outcome: outcome.clone(),
        feasible: None,
        feasibility_reason: None,
        sim_time_s: Some(num("sim_time_s")?),
        min_clearance_m: clearance,
        collisions: Some(int("collisions")?),
        collisions_at_fault: Some(int("collisions_at_fault")?),
        tick_us_p99: Some(num("controller.step_us.p99")?),
        tick_us_max: Some(num("controller.step_us.max")?),
        planner_solve_ms_max: Some(num("planner.solve_ms.max")?),
        wall_s: 0.0,
        note: get("abort_reason")
            .ok()
            .and_then(|a| a.as_str())
            .map(|a| format!("run aborted: {a}")),
    };
    Ok((outcome, row))
}

/// A running child.
struct Job {
    index: usize,
    child: Child,
    dir: PathBuf,
    t0: Instant,
}

struct Plan {
    files: Vec<PathBuf>,
    names: Vec<String>,
    labels: BTreeMap<String, (bool, String)>,
}

/// The sorted scenario files of `dir`, their names, and fields.json's labels when present.
fn list(dir: &Path) -> Result<Plan, String> {
    let rd = std::fs::read_dir(dir).map_err(|e| format!("cannot read {}: {e}", dir.display()))?;
    let mut files: Vec<PathBuf> = rd
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml") && p.is_file())
        .collect();
    files.sort();
    let names = files
        .iter()
        .map(|f| config::load_scenario(f).map_or_else(|_| stem(f), |l| l.scenario.name))
        .collect();
    let mut labels = BTreeMap::new();
    let fj = dir.join("fields.json");
    if fj.exists() {
        let text = std::fs::read_to_string(&fj)
            .map_err(|e| format!("cannot read {}: {e}", fj.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| format!("{} is not JSON: {e}", fj.display()))?;
        for f in v["fields"].as_array().into_iter().flatten() {
            if let (Some(file), Some(feasible)) = (f["file"].as_str(), f["feasible"].as_bool()) {
                labels.insert(
                    file.to_string(),
                    (feasible, f["reason"].as_str().unwrap_or("").to_string()),
                );
            }
        }
    }
    Ok(Plan {
        files,
        names,
        labels,
    })
}

fn stem(p: &Path) -> String {
    p.file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned())
}

/// `K/N` → the 0-based range of the K-th of N contiguous equal slices of `total`.
pub fn shard_range(spec: &str, total: usize) -> Result<(std::ops::Range<usize>, String), String> {
    let (k, n) = spec
        .split_once('/')
        .and_then(|(k, n)| {
            Some((
                k.trim().parse::<usize>().ok()?,
                n.trim().parse::<usize>().ok()?,
            ))
        })
        .ok_or_else(|| format!("--shard {spec}: expected K/N, e.g. 3/8"))?;
    if n == 0 || k == 0 || k > n {
        return Err(format!("--shard {spec}: need 1 ≤ K ≤ N"));
    }
    Ok(((k - 1) * total / n..k * total / n, format!("{k}/{n}")))
}

fn spawn_run(
    exe: &Path,
    file: &Path,
    dir: &Path,
    controller: &str,
    method: Option<&str>,
) -> Result<Child, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let out = File::create(dir.join("run.stdout.log"))
        .map_err(|e| format!("cannot create run.stdout.log: {e}"))?;
    let err = File::create(dir.join("run.stderr.log"))
        .map_err(|e| format!("cannot create run.stderr.log: {e}"))?;
    let mut cmd = Command::new(exe);
    cmd.arg("run")
        .arg(file)
        .arg("--out")
        .arg(dir)
        .arg("--controller")
        .arg(controller)
        // run.mcap and plots.svg only for the runs kept (`finish`): most runs are deleted.
        .arg("--no-views");
    if let Some(m) = method {
        cmd.arg("--method").arg(m);
    }
    cmd.stdin(Stdio::null()).stdout(out).stderr(err);
    // Own process group (Ctrl-C reaches the campaign, which stops each run in order), and a
    // run whose campaign dies is told to stop (SIGTERM: it stops its three processes).
    cmd.process_group(0);
    // SAFETY: prctl is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            Ok(())
        });
    }
    cmd.spawn()
        .map_err(|e| format!("cannot start {}: {e}", exe.display()))
}

fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    lines[lines.len().saturating_sub(n)..].join(" | ")
}

fn progress_line(done: usize, total: usize, t0: Instant, rows: &[Row], running: usize) -> String {
    let mut c = counts();
    for r in rows {
        *c.entry(r.outcome.clone()).or_default() += 1;
    }
    let mins = t0.elapsed().as_secs_f64() / 60.0;
    let rate = if mins > 0.0 { done as f64 / mins } else { 0.0 };
    let mut s = format!(
        "[{done:>w$}/{total}] {rate:5.1} fields/min |",
        w = total.to_string().len()
    );
    for (k, v) in &c {
        let short = if k == "goal_reached" {
            "goal"
        } else {
            k.as_str()
        };
        s.push_str(&format!(" {short} {v}"));
    }
    let at_fault: u64 = rows.iter().filter_map(|r| r.collisions_at_fault).sum();
    s.push_str(&format!(" | at fault {at_fault} | running {running}"));
    s
}

/// Options of one campaign.
struct Opts {
    jobs: usize,
    out: PathBuf,
    controller: String,
    method: Option<String>,
    shard: Option<String>,
}

/// Prints a usage error (a check the parser cannot make, or an unusable folder); returns exit
/// code 2.
fn usage(msg: &str) -> i32 {
    eprintln!("truck-sim: {msg}; see truck-sim campaign --help");
    2
}

/// `truck-sim campaign ...` (and `campaign merge ...`).
pub fn command(args: &CampaignArgs) -> i32 {
    if let Some(CampaignCommand::Merge(m)) = &args.merge {
        return merge(m);
    }
    let jobs = args.jobs.unwrap_or_else(default_jobs);
    if jobs == 0 {
        return usage("--jobs 0: at least 1");
    }
    let controller = args.controller.as_str().to_string();
    let method = args.method.map(|m| m.as_str().to_string());
    let out = args.out.clone();
    let generate = match (args.generate, args.seed) {
        (Some(n), Some(s)) => Some((n, s)),
        (None, None) => None,
        _ => return usage("--generate N needs --seed S (and --seed belongs to --generate)"),
    };
    if generate.is_none() && args.moving {
        return usage("--moving belongs to --generate N --seed S");
    }
    let dir = match (&generate, &args.dir) {
        (None, Some(d)) => d.clone(),
        (Some(_), None) => out.join("fields"),
        (None, None) => return usage("expected one scenario folder DIR, or --generate N --seed S"),
        (Some(_), Some(_)) => {
            return usage("either a folder DIR or --generate N --seed S, not both")
        }
    };
    if let Some((n, s)) = generate {
        if let Err(e) = generate::write_fields(&dir, n, s, args.moving, jobs) {
            eprintln!("truck-sim: {e}");
            return 1;
        }
    }
    let plan = match list(&dir) {
        Ok(p) => p,
        Err(e) => return usage(&e),
    };
    if plan.files.is_empty() {
        return usage(&format!("{} holds no .toml scenario files", dir.display()));
    }
    let (range, shard) = match &args.shard {
        None => (0..plan.files.len(), None),
        Some(s) => match shard_range(s, plan.files.len()) {
            Ok((r, s)) => (r, Some(s)),
            Err(e) => return usage(&e),
        },
    };
    run_campaign(
        &plan,
        range,
        &dir,
        &Opts {
            jobs,
            out,
            controller,
            method,
            shard,
        },
    )
}

fn run_campaign(plan: &Plan, range: std::ops::Range<usize>, dir: &Path, o: &Opts) -> i32 {
    let exe = match std::env::current_exe() {
        Ok(e) => e,
        Err(e) => return usage(&format!("cannot locate truck-sim: {e}")),
    };
    let runs_dir = o.out.join("runs");
    let fail_dir = o.out.join("failures");
    for d in [&runs_dir, &fail_dir] {
        let _ = std::fs::remove_dir_all(d);
        if let Err(e) = std::fs::create_dir_all(d) {
            return usage(&format!("cannot create {}: {e}", d.display()));
        }
    }
    process::install_termination_handler();
    let todo: Vec<usize> = range.collect();
    let total = todo.len();
    eprintln!(
        "campaign: {total} scenarios of {}{} with {} jobs, controller {}{} -> {}",
        dir.display(),
        o.shard
            .as_ref()
            .map_or(String::new(), |s| format!(" (shard {s})")),
        o.jobs,
        o.controller,
        o.method
            .as_ref()
            .map_or(String::new(), |m| format!(", method {m}")),
        o.out.display()
    );
    let tty = std::io::stderr().is_terminal();
    let t0 = Instant::now();
    let mut next = 0;
    let mut running: Vec<Job> = Vec::new();
    let mut rows: Vec<Row> = Vec::new();
    let mut failures: Vec<Failure> = Vec::new();
    let mut last_print = Instant::now();
    let mut interrupted = false;
    let mut printed = 0;
    loop {
        if process::terminate_requested() {
            interrupted = true;
            break;
        }
        while running.len() < o.jobs && next < total {
            let i = todo[next];
            next += 1;
            let rdir = runs_dir.join(stem(&plan.files[i]));
            match spawn_run(
                &exe,
                &plan.files[i],
                &rdir,
                &o.controller,
                o.method.as_deref(),
            ) {
                Ok(child) => running.push(Job {
                    index: i,
                    child,
                    dir: rdir,
                    t0: Instant::now(),
                }),
                Err(e) => {
                    let (row, fail) = finish(plan, i, &rdir, None, Some(e), 0.0, o);
                    rows.push(row);
                    failures.extend(fail);
                }
            }
        }
        if running.is_empty() && next >= total {
            break;
        }
        let mut k = 0;
        while k < running.len() {
            match running[k].child.try_wait() {
                Ok(None) => k += 1,
                res => {
                    let j = running.swap_remove(k);
                    let status = res.ok().flatten();
                    let (row, fail) = finish(
                        plan,
                        j.index,
                        &j.dir,
                        status,
                        None,
                        j.t0.elapsed().as_secs_f64(),
                        o,
                    );
                    rows.push(row);
                    failures.extend(fail);
                }
            }
        }
        let el = last_print.elapsed().as_secs_f64();
        let due = if tty {
            el >= 0.5
        } else {
            (el >= 5.0 && printed != rows.len()) || el >= 30.0
        };
        if due {
            last_print = Instant::now();
            printed = rows.len();
            let line = progress_line(rows.len(), total, t0, &rows, running.len());
            if tty {
                eprint!("\r{line}");
            } else {
                eprintln!("{line}");
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    if interrupted {
        eprintln!(
            "\ncampaign: interrupted: stopping {} runs; campaign.json gets the {} that finished",
            running.len(),
            rows.len()
        );
        for j in &running {
            // SAFETY: plain kill(2) on our own child.
            unsafe {
                libc::kill(j.child.id() as i32, libc::SIGTERM);
            }
        }
        let stop = Instant::now();
        for j in &mut running {
            loop {
                if let Ok(Some(_)) = j.child.try_wait() {
                    break;
                }
                if stop.elapsed() > Duration::from_secs(5) {
                    let _ = j.child.kill();
                    let _ = j.child.wait();
                    break;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = std::fs::remove_dir_all(&j.dir);
        }
    }
    let line = progress_line(rows.len(), total, t0, &rows, 0);
    if tty {
        eprintln!("\r{line}");
    } else {
        eprintln!("{line}");
    }
    let _ = std::fs::remove_dir(&runs_dir);
    let wall = t0.elapsed().as_secs_f64();
    let aborted = rows.iter().any(|r| r.outcome == "aborted");
    let c = summarise(
        rows,
        failures,
        &o.controller,
        o.method.clone(),
        wall,
        o.jobs,
        dir.display().to_string(),
        o.shard.clone(),
        total,
        interrupted,
    );
    let path = o.out.join("campaign.json");
    let json = serde_json::to_string_pretty(&c).expect("campaign.json serializes");
    if let Err(e) = std::fs::write(&path, json + "\n") {
        eprintln!("truck-sim: cannot write {}: {e}", path.display());
        return 1;
    }
    print!("{}", table(&c));
    println!("  wrote {}", path.display());
    if aborted || interrupted {
        1
    } else {
        0
    }
}

/// Reads a finished run, keeps or deletes its folder, and returns its row (and failure).
fn finish(
    plan: &Plan,
    i: usize,
    rdir: &Path,
    status: Option<std::process::ExitStatus>,
    spawn_error: Option<String>,
    wall_s: f64,
    o: &Opts,
) -> (Row, Option<Failure>) {
    let file = &plan.files[i];
    let fname = file
        .file_name()
        .map_or_else(String::new, |f| f.to_string_lossy().into_owned());
    let label = plan.labels.get(&fname).cloned();
    let mut row = match spawn_error {
        Some(e) => Err(e),
        None => read_report(&rdir.join("report.json")).map(|(_, r)| r),
    }
    .unwrap_or_else(|e| Row {
        scenario: plan.names[i].clone(),
        file: String::new(),
        outcome: "aborted".into(),
        feasible: None,
        feasibility_reason: None,
        sim_time_s: None,
        min_clearance_m: None,
        collisions: None,
        collisions_at_fault: None,
        tick_us_p99: None,
        tick_us_max: None,
        planner_solve_ms_max: None,
        wall_s: 0.0,
        note: Some(format!(
            "{e}; exit {}; stderr: {}",
            status.map_or("unknown".into(), |s| s.to_string()),
            tail(&rdir.join("run.stderr.log"), 3)
        )),
    });
    row.file = fname;
    row.wall_s = wall_s;
    row.feasible = label.as_ref().map(|l| l.0);
    row.feasibility_reason = label.and_then(|l| (!l.0).then_some(l.1));
    if row.outcome == "goal_reached" {
        let _ = std::fs::remove_dir_all(rdir);
        return (row, None);
    }
    let st = stem(file);
    let keep = o.out.join("failures").join(&st);
    let _ = std::fs::remove_dir_all(&keep);
    let moved = std::fs::rename(rdir, &keep).is_ok() || std::fs::create_dir_all(&keep).is_ok();
    let scen = keep.join("scenario.toml");
    if !moved || std::fs::copy(file, &scen).is_err() {
        let lost = format!("could not keep the run's output in {}", keep.display());
        row.note = Some(match row.note.take() {
            Some(n) => format!("{n}; {lost}"),
            None => lost,
        });
    } else if keep.join("log").is_dir() {
        // As `truck-sim replay` would; a failure to write them is on stderr, the row stands.
        match crate::replay::run_scenario(&keep, None) {
            Ok(loaded) => {
                crate::replay::write_views(&keep, &loaded);
            }
            Err(e) => eprintln!("{e}"),
        }
    }
    let mut rerun = format!(
        "truck-sim run {} --controller {}",
        scen.display(),
        o.controller
    );
    if let Some(m) = &o.method {
        rerun.push_str(&format!(" --method {m}"));
    }
    let fail = Failure {
        scenario: row.scenario.clone(),
        outcome: row.outcome.clone(),
        feasible: row.feasible,
        dir: keep.display().to_string(),
        rerun,
        note: row.note.clone(),
    };
    (row, Some(fail))
}

fn opt(v: Option<f64>, prec: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.prec$}"))
}

/// The summary table printed at the end of a campaign or a merge.
pub fn table(c: &CampaignJson) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "campaign: {} runs of {}{} ({} controller{}){} | {:.1} fields/min ({:.1} min wall, {} jobs)\n",
        c.runs,
        c.source,
        c.shard
            .as_ref()
            .map_or(String::new(), |k| format!(", shard {k}")),
        c.controller,
        c.method
            .as_ref()
            .map_or(String::new(), |m| format!(", method {m}")),
        if c.interrupted {
            format!(" INTERRUPTED after {} of {}", c.runs, c.planned)
        } else {
            String::new()
        },
        c.fields_per_minute,
        c.wall_s / 60.0,
        c.jobs
    ));
    s.push_str(&format!(
        "  {:<14} {:>9} {:>11} {:>6}\n",
        "outcome", "feasible", "infeasible", "all"
    ));
    for (k, v) in &c.outcomes {
        s.push_str(&format!(
            "  {:<14} {:>9} {:>11} {:>6}\n",
            k,
            c.outcomes_feasible.get(k).copied().unwrap_or(0),
            c.outcomes_infeasible.get(k).copied().unwrap_or(0),
            v
        ));
    }
    s.push_str(&format!(
        "  {:<14} {:>9} {:>11} {:>6}\n",
        "fields", c.feasible_fields, c.infeasible_fields, c.runs
    ));
    s.push_str(&format!(
        "  goal rate over feasible fields {} | collisions {} ({} at fault{}) | min clearance p1 {} m, p50 {} m\n",
        c.goal_rate_feasible
            .map_or("-".into(), |g| format!("{:.1} %", 100.0 * g)),
        c.collisions,
        c.collisions_at_fault,
        if c.collisions_unknown_runs > 0 {
            format!(", {} runs without a count", c.collisions_unknown_runs)
        } else {
            String::new()
        },
        opt(c.min_clearance_m.p1, 2),
        opt(c.min_clearance_m.p50, 2)
    ));
    s.push_str(&format!(
        "  controller step p99 (99th pct over runs) {} µs, max {} µs | planner solve max {} ms\n",
        opt(c.tick_us.p99, 0),
        opt(c.tick_us.max, 0),
        opt(c.planner_solve_ms.max, 1)
    ));
    if !c.failures.is_empty() {
        s.push_str(&format!(
            "  {} runs did not reach the goal; each kept with its scenario.toml and re-run command:\n",
            c.failures.len()
        ));
        for f in c.failures.iter().take(20) {
            s.push_str(&format!(
                "    {:<16} {:<10}{} {}\n",
                f.scenario,
                f.outcome,
                if f.feasible == Some(false) {
                    " (infeasible)"
                } else {
                    ""
                },
                f.rerun
            ));
        }
        if c.failures.len() > 20 {
            s.push_str(&format!(
                "    ... and {} more (campaign.json)\n",
                c.failures.len() - 20
            ));
        }
    }
    s
}

#[cfg(test)]
mod tests;
