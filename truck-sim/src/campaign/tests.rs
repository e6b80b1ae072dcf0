//! Unit tests of the campaign runner: shard slices, and reading a run's report.json.

use super::*;

#[test]
fn shards_are_contiguous_equal_slices_that_cover_everything() {
    for total in [0, 1, 7, 30, 200] {
        for n in 1..=9 {
            let mut next = 0;
            for k in 1..=n {
                let (r, _) = shard_range(&format!("{k}/{n}"), total).unwrap();
                assert_eq!(r.start, next);
                assert!(r.len() <= total / n + 1 && r.len() + 1 >= total / n);
                next = r.end;
            }
            assert_eq!(next, total);
        }
    }
    assert!(shard_range("0/3", 10).is_err());
    assert!(shard_range("4/3", 10).is_err());
    assert!(shard_range("x", 10).is_err());
}

#[test]
fn a_report_without_a_needed_field_is_an_error_not_a_default() {
    let dir = std::env::temp_dir().join(format!("campaign-unit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("report.json");
    let good = r#"{"scenario": "s", "outcome": "goal_reached", "sim_time_s": 3.0,
        "min_clearance_m": null, "collisions": 0, "collisions_at_fault": 0,
        "controller": {"step_us": {"p99": 5.0, "max": 9.0}},
        "planner": {"solve_ms": {"max": 2.0}}}"#;
    std::fs::write(&p, good).unwrap();
    let (o, r) = read_report(&p).unwrap();
    assert_eq!(o, "goal_reached");
    assert_eq!(r.min_clearance_m, None);
    assert_eq!(r.tick_us_max, Some(9.0));
    std::fs::write(&p, good.replace("\"collisions_at_fault\": 0,", "")).unwrap();
    let e = read_report(&p).unwrap_err();
    assert!(e.contains("collisions_at_fault"), "{e}");
    std::fs::write(&p, "{").unwrap();
    assert!(read_report(&p).is_err());
    std::fs::remove_file(&p).unwrap();
    assert!(read_report(&p).unwrap_err().contains("no report.json"));
    let _ = std::fs::remove_dir_all(&dir);
}
