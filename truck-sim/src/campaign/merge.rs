//! `truck-sim campaign merge OUT1 OUT2 ... --out OUT`: combines the campaign.json files of
//! shards (`campaign --shard K/N`) of one set-up into one, as if the campaign had run whole;
//! shards of different controllers or methods, or a scenario in two shards, are refused.

use super::{summarise, table, usage, CampaignJson};
use crate::cli::MergeArgs;
use std::collections::BTreeMap;
use std::path::Path;

/// `truck-sim campaign merge OUT1 OUT2 ... --out OUT`.
pub(super) fn merge(args: &MergeArgs) -> i32 {
    let out = args.out.as_str();
    let inputs = &args.inputs;
    let mut parts = Vec::new();
    for d in inputs {
        let p = Path::new(d).join("campaign.json");
        let text = match std::fs::read_to_string(&p) {
            Ok(t) => t,
            Err(e) => return usage(&format!("cannot read {}: {e}", p.display())),
        };
        match serde_json::from_str::<CampaignJson>(&text) {
            Ok(c) => parts.push(c),
            Err(e) => return usage(&format!("{} is not a campaign.json: {e}", p.display())),
        }
    }
    let controller = parts[0].controller.clone();
    let method = parts[0].method.clone();
    if let Some(p) = parts
        .iter()
        .position(|c| c.controller != controller || c.method != method)
    {
        return usage(&format!(
            "{} ran controller {} (method {:?}), {} ran {} ({:?}): merge campaigns of one set-up",
            inputs[0], controller, method, inputs[p], parts[p].controller, parts[p].method
        ));
    }
    let mut seen: BTreeMap<String, &str> = BTreeMap::new();
    let mut rows = Vec::new();
    let mut failures = Vec::new();
    for (c, d) in parts.iter().zip(inputs) {
        for r in &c.rows {
            if let Some(other) = seen.insert(r.file.clone(), d) {
                return usage(&format!("{} ran in both {other} and {d}", r.file));
            }
            rows.push(r.clone());
        }
        failures.extend(c.failures.iter().cloned());
    }
    let mut sources: Vec<&str> = parts.iter().map(|c| c.source.as_str()).collect();
    sources.dedup();
    let mut c = summarise(
        rows,
        failures,
        &controller,
        method,
        parts.iter().map(|c| c.wall_s).sum(),
        parts[0].jobs,
        sources.join(", "),
        None,
        parts.iter().map(|c| c.planned).sum(),
        parts.iter().any(|c| c.interrupted),
    );
    c.merged_from = inputs.to_vec();
    if let Err(e) = std::fs::create_dir_all(out) {
        return usage(&format!("cannot create {out}: {e}"));
    }
    let path = Path::new(out).join("campaign.json");
    let json = serde_json::to_string_pretty(&c).expect("campaign.json serializes");
    if let Err(e) = std::fs::write(&path, json + "\n") {
        eprintln!("truck-sim: cannot write {}: {e}", path.display());
        return 1;
    }
    print!("{}", table(&c));
    println!(
        "  wrote {} (merged from {})",
        path.display(),
        inputs.join(", ")
    );
    if c.rows.iter().any(|r| r.outcome == "aborted") || c.interrupted {
        1
    } else {
        0
    }
}
