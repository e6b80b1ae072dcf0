//! `truck-sim generate` and `truck-sim campaign` end to end: the generator is deterministic and
//! writes valid scenarios, a small campaign writes the campaign.json of INTERFACES.md and keeps
//! only its failures, and two shards merged give the whole campaign's counts.
use std::path::Path;
use std::time::Duration;
use tests::*;

fn generate(dir: &Path, count: usize, seed: u64, moving: bool) {
    let mut args = vec![
        "generate".to_string(),
        dir.to_str().unwrap().to_string(),
        "--count".into(),
        count.to_string(),
        "--seed".into(),
        seed.to_string(),
    ];
    if moving {
        args.push("--moving".into());
    }
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = truck_sim(&a, Duration::from_secs(600));
    assert!(
        o.status.success(),
        "generate failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Every file of `dir`, name → bytes.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

fn campaign_json(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("campaign.json"))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.join("campaign.json").display()));
    serde_json::from_str(&text).expect("campaign.json is JSON")
}

fn campaign(args: &[&str]) -> serde_json::Value {
    let o = truck_sim(args, Duration::from_secs(1800));
    assert!(
        o.status.success(),
        "campaign {args:?} failed ({}): {}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let out = args
        .iter()
        .position(|a| *a == "--out")
        .map(|i| args[i + 1])
        .expect("--out");
    campaign_json(Path::new(out))
}

#[test]
fn generate_is_deterministic_and_writes_valid_labelled_scenarios() {
    let base = out_dir("generate");
    let (a, b, c) = (base.join("a"), base.join("b"), base.join("c"));
    generate(&a, 12, 4242, true);
    generate(&b, 12, 4242, true);
    generate(&c, 12, 4243, true);
    let (fa, fb, fc) = (files(&a), files(&b), files(&c));
    assert_eq!(fa.len(), 13, "12 scenarios and fields.json");
    assert!(fa == fb, "same N and S, different bytes");
    for ((na, ba), (_, bc)) in fa.iter().zip(&fc) {
        if na.ends_with(".toml") {
            assert!(ba != bc, "{na}: another seed gave the same field");
        }
    }
    let fields: serde_json::Value =
        serde_json::from_slice(&fa.iter().find(|f| f.0 == "fields.json").unwrap().1).unwrap();
    let list = fields["fields"].as_array().unwrap();
    assert_eq!(list.len(), 12);
    for (i, f) in list.iter().enumerate() {
        let name = format!("gen_4242_{i:04}");
        assert_eq!(f["name"], name.as_str());
        assert_eq!(f["file"], format!("{name}.toml").as_str());
        assert!(f["feasible"].is_boolean() && f["reason"].is_string(), "{f}");
        let l = config::load_scenario(&a.join(format!("{name}.toml")))
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(l.scenario.name, name);
        let n = l.scenario.static_obstacles.len();
        assert!((4..=18).contains(&n), "{name}: {n} static obstacles");
        assert!(
            (1..=3).contains(&l.scenario.moving_obstacles.len()),
            "{name}"
        );
        // The campaign chooses the controller: the files leave it at the default.
        let text = std::fs::read_to_string(a.join(format!("{name}.toml"))).unwrap();
        assert!(!text.contains("[controller"), "{name}: {text}");
        assert_eq!(
            l.params.controller.kind,
            config::ControllerKind::Mpc,
            "{name}"
        );
    }
    // The count does not change a field: the first 5 of 12 are the 5 of a count of 5.
    let d = base.join("d");
    generate(&d, 5, 4242, true);
    for (n, bytes) in files(&d) {
        if n.ends_with(".toml") {
            assert!(fa.iter().any(|(m, b)| *m == n && *b == bytes), "{n}");
        }
    }
    let check = truck_sim(
        &["check", a.join("gen_4242_0003.toml").to_str().unwrap()],
        Duration::from_secs(60),
    );
    assert!(check.status.success());
    let _ = std::fs::remove_dir_all(&base);
}

/// The fields of INTERFACES.md's campaign.json.
fn assert_contract(c: &serde_json::Value, runs: u64) {
    assert_eq!(c["runs"], runs, "{c}");
    assert_eq!(c["controller"], "mpc");
    for o in ["goal_reached", "timeout", "collision", "no_path", "aborted"] {
        assert!(c["outcomes"][o].is_u64(), "outcomes.{o}: {}", c["outcomes"]);
    }
    let sum: u64 = c["outcomes"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(sum, runs);
    for k in [
        "collisions",
        "collisions_at_fault",
        "infeasible_fields",
        "feasible_fields",
    ] {
        assert!(c[k].is_u64(), "{k}: {c}");
    }
    assert!(c["collisions_at_fault"].as_u64().unwrap() <= c["collisions"].as_u64().unwrap());
    for k in ["p1", "p50"] {
        assert!(c["min_clearance_m"][k].is_f64(), "min_clearance_m.{k}");
    }
    for k in ["p99", "max"] {
        assert!(c["tick_us"][k].is_f64(), "tick_us.{k}");
    }
    assert!(c["planner_solve_ms"]["max"].is_f64());
    assert!(c["fields_per_minute"].as_f64().unwrap() > 0.0);
    assert_eq!(c["rows"].as_array().unwrap().len() as u64, runs);
    let failed = runs - c["outcomes"]["goal_reached"].as_u64().unwrap();
    let failures = c["failures"].as_array().unwrap();
    assert_eq!(failures.len() as u64, failed);
    for f in failures {
        let dir = Path::new(f["dir"].as_str().unwrap());
        assert!(dir.join("scenario.toml").exists(), "{f}");
        assert!(dir.join("report.json").exists(), "{f}");
        // Runs go with --no-views; the campaign writes run.mcap and plots.svg of those it keeps.
        if dir.join("log").is_dir() {
            assert!(dir.join("run.mcap").exists(), "{f}");
            assert!(dir.join("plots.svg").exists(), "{f}");
        }
        let rerun = f["rerun"].as_str().unwrap();
        assert_eq!(
            rerun,
            format!(
                "truck-sim run {} --controller mpc",
                dir.join("scenario.toml").display()
            )
        );
        assert_ne!(f["outcome"], "goal_reached");
    }
}

#[test]
fn a_small_campaign_writes_the_contract_and_two_merged_shards_equal_it() {
    let base = out_dir("campaign");
    let whole = base.join("whole");
    let w = whole.to_str().unwrap();
    let c = campaign(&[
        "campaign",
        "--generate",
        "4",
        "--seed",
        "515",
        "--jobs",
        "2",
        "--out",
        w,
    ]);
    assert_contract(&c, 4);
    assert_eq!(c["planned"], 4);
    // Only the failures are kept.
    let kept: Vec<String> = std::fs::read_dir(whole.join("failures"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(kept.len(), c["failures"].as_array().unwrap().len());
    assert!(
        !whole.join("runs").exists(),
        "successful runs' folders are deleted"
    );

    let fields = whole.join("fields");
    let f = fields.to_str().unwrap();
    let mut shards = Vec::new();
    for k in 1..=2 {
        let out = base.join(format!("shard{k}"));
        let s = campaign(&[
            "campaign",
            f,
            "--shard",
            &format!("{k}/2"),
            "--jobs",
            "2",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(s["runs"], 2);
        assert_eq!(s["shard"], format!("{k}/2").as_str());
        shards.push(out);
    }
    let merged = base.join("merged");
    let o = truck_sim(
        &[
            "campaign",
            "merge",
            shards[0].to_str().unwrap(),
            shards[1].to_str().unwrap(),
            "--out",
            merged.to_str().unwrap(),
        ],
        Duration::from_secs(60),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = campaign_json(&merged);
    assert_contract(&m, 4);
    // Lockstep runs are deterministic: the same fields give the same counts and rows.
    for k in [
        "outcomes",
        "collisions",
        "collisions_at_fault",
        "infeasible_fields",
    ] {
        assert_eq!(m[k], c[k], "{k}");
    }
    assert_eq!(m["min_clearance_m"], c["min_clearance_m"]);
    let names = |v: &serde_json::Value| -> Vec<(String, String)> {
        v["rows"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                (
                    r["file"].as_str().unwrap().to_string(),
                    r["outcome"].as_str().unwrap().to_string(),
                )
            })
            .collect()
    };
    assert_eq!(names(&m), names(&c));
    // A shard merged twice is refused.
    let o = truck_sim(
        &[
            "campaign",
            "merge",
            shards[0].to_str().unwrap(),
            shards[0].to_str().unwrap(),
            "--out",
            base.join("twice").to_str().unwrap(),
        ],
        Duration::from_secs(60),
    );
    assert_eq!(o.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&base);
}

/// The CI campaign: 30 fields from fixed seeds, 15 static and 15 with moving obstacles,
/// MPC: 0 collisions and 30 goals. (Session 8: 3 of 30 failed, gen_1500_0005 no_path,
/// gen_2500_0002 and gen_2500_0013 collisions; all 30 pass since session 9's rear and side
/// radars.) About 70 s on two cores.
#[test]
fn ci_campaign_of_30_fields_reaches_every_goal_without_a_collision() {
    let base = out_dir("ci-campaign");
    let mut failed = Vec::new();
    for (seed, moving) in [(1500u64, false), (2500, true)] {
        let out = base.join(format!("s{seed}"));
        let mut args = vec![
            "campaign".to_string(),
            "--generate".into(),
            "15".into(),
            "--seed".into(),
            seed.to_string(),
            "--out".into(),
            out.to_str().unwrap().to_string(),
        ];
        if moving {
            args.push("--moving".into());
        }
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let c = campaign(&a);
        assert_eq!(c["runs"], 15);
        for r in c["rows"].as_array().unwrap() {
            if r["outcome"] != "goal_reached" || r["collisions"] != 0 {
                failed.push(format!(
                    "{} {} (collisions {}, feasible {})",
                    r["scenario"], r["outcome"], r["collisions"], r["feasible"]
                ));
            }
        }
    }
    assert!(
        failed.is_empty(),
        "{} of 30 fields failed: {failed:#?}",
        failed.len()
    );
    let _ = std::fs::remove_dir_all(&base);
}

/// The campaign runs each field with `--no-views` and writes run.mcap and plots.svg only for
/// the runs it keeps: a folder of `straight` (goal: deleted) and `no_path` (kept).
#[test]
fn a_campaign_writes_run_mcap_and_plots_only_for_the_runs_it_keeps() {
    let base = out_dir("campaign-views");
    let fields = base.join("fields");
    std::fs::create_dir_all(&fields).unwrap();
    for name in ["straight", "no_path"] {
        std::fs::copy(scenario(name), fields.join(format!("{name}.toml"))).unwrap();
    }
    let out = base.join("out");
    let c = campaign(&[
        "campaign",
        fields.to_str().unwrap(),
        "--jobs",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(c["outcomes"]["goal_reached"], 1, "{c}");
    assert_eq!(c["outcomes"]["no_path"], 1, "{c}");
    let kept = out.join("failures").join("no_path");
    for f in ["run.mcap", "plots.svg", "trajectory.svg", "report.json"] {
        assert!(
            kept.join(f).exists(),
            "{} is missing",
            kept.join(f).display()
        );
    }
    let svg = std::fs::read_to_string(kept.join("plots.svg")).unwrap();
    assert!(
        svg.contains("no_path"),
        "the plots' title names the outcome"
    );
}
