//! `truck-sim replay DIR`: rebuilds `run.mcap` and `plots.svg` of a past run from its logs
//! (`log/*.bin`, `wall/*.bin`, `can.log`) and its scenario (`DIR/scenario.toml`, or
//! `--scenario`). `truck-sim run` writes both the same way once its logs are flushed, so a
//! replay of an unchanged run directory gives the same two files.

use crate::cli::ReplayArgs;
use crate::{mcap_out, plots};
use config::Loaded;
use std::path::Path;

/// Writes `dir/run.mcap` and `dir/plots.svg`; returns the summary line's part naming what was
/// written ("run.mcap (… MB), plots.svg, "), and reports failures on stderr.
pub fn write_views(dir: &Path, loaded: &Loaded) -> String {
    let mut wrote = String::new();
    match mcap_out::write(dir, loaded) {
        Ok(w) => wrote.push_str(&format!(
            "{} ({:.2} MB), ",
            mcap_out::FILE,
            w.bytes as f64 / 1e6
        )),
        Err(e) => eprintln!("truck-sim: {}: {e}", dir.join(mcap_out::FILE).display()),
    }
    match plots::plots_svg(dir, loaded)
        .and_then(|svg| std::fs::write(dir.join(plots::FILE), svg).map_err(|e| e.to_string()))
    {
        Ok(()) => wrote.push_str(&format!("{}, ", plots::FILE)),
        Err(e) => eprintln!("truck-sim: {}: {e}", dir.join(plots::FILE).display()),
    }
    wrote
}

/// The scenario of the run in `dir`: `scenario`, else `DIR/scenario.toml`, with the command
/// line's overrides of the run (seed, controller) as `DIR/report.json` recorded them. The error
/// is the loader's message and a line naming the file.
pub fn run_scenario(dir: &Path, scenario: Option<&Path>) -> Result<Loaded, String> {
    let path = scenario.map_or_else(|| dir.join("scenario.toml"), Path::to_path_buf);
    let mut loaded = config::load_scenario(&path).map_err(|e| {
        format!(
            "{e}truck-sim: {} is not a valid scenario (give the run's with --scenario)",
            path.display()
        )
    })?;
    if let Ok(text) = std::fs::read_to_string(dir.join("report.json")) {
        if let Ok(r) = serde_json::from_str::<serde_json::Value>(&text) {
            if let Some(seed) = r.get("seed").and_then(|v| v.as_u64()) {
                loaded.scenario.seed = seed;
            }
            if let Some(k) = r
                .get("controller_kind")
                .and_then(|v| v.as_str())
                .and_then(|k| k.parse().ok())
            {
                loaded.params.controller.kind = k;
            }
        }
    }
    Ok(loaded)
}

/// The `replay` command.
pub fn command(args: &ReplayArgs) -> i32 {
    let dir = &args.dir;
    if !dir.join("log").is_dir() {
        eprintln!(
            "truck-sim: {} is not a run directory (no log/ folder)",
            dir.display()
        );
        return 2;
    }
    let loaded = match run_scenario(dir, args.scenario.as_deref()) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("{e}");
            return 2;
        }
    };
    let mut ok = true;
    match mcap_out::write(dir, &loaded) {
        Ok(w) => {
            let n: u64 = w.channels.iter().map(|c| c.messages).sum();
            println!(
                "{}: {} channels, {} messages, {:.2} MB, log time {}",
                dir.join(mcap_out::FILE).display(),
                w.channels.len(),
                n,
                w.bytes as f64 / 1e6,
                if w.wall_clock {
                    "wall clock (realtime run)"
                } else {
                    "sim time"
                }
            );
            for c in &w.channels {
                println!("  {:<20} {:<26} {:>7}", c.topic, c.schema, c.messages);
            }
        }
        Err(e) => {
            eprintln!("truck-sim: {}: {e}", dir.join(mcap_out::FILE).display());
            ok = false;
        }
    }
    match plots::plots_svg(dir, &loaded) {
        Ok(svg) => match std::fs::write(dir.join(plots::FILE), svg) {
            Ok(()) => println!("{}", dir.join(plots::FILE).display()),
            Err(e) => {
                eprintln!("truck-sim: {}: {e}", dir.join(plots::FILE).display());
                ok = false;
            }
        },
        Err(e) => {
            eprintln!("truck-sim: {e}");
            ok = false;
        }
    }
    if ok {
        0
    } else {
        1
    }
}
