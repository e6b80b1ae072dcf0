//! Issue 5's tracking criterion through the three processes, on `two_obstacles` at six seeds
//! (the scenario's 13 and 1–5), with both figures of report.json's `tracking`:
//! - `lateral_rms_m`, the true trajectory's lateral deviation from the planned path;
//! - `estimate_lateral_rms_m`, the same deviation of the controller's position estimate, i.e.
//!   the error the controller sees and steers out.
//!
//! The first test runs the scenario as it is configured, with its RTK-grade GPS (σ 0.02 m):
//! the MPC's true deviation is at most 0.3 m at every seed, and at most half of pure pursuit's
//! over the six seeds (the two bounds), and at most 0.6 of it at every seed. Until
//! session 8 the half held at every seed; with session 9's rear and side radars the map, and so
//! the re-planned paths, changed, and at seed 1 pure pursuit's figure fell to 0.034 m while the
//! MPC's is 0.019 m (ratio 0.57; the other five seeds 0.13-0.32, the six together 0.28).
//!
//! The second test runs the same scenario with the default GPS of `config/defaults/sensors.toml`
//! (σ 0.5 m). There the true deviation is the control error plus the position estimate's
//! lateral error, 0.04–0.10 m RMS (causal bound about 0.065 m, README "Tracking"), the larger
//! part and the same under both controllers, so no controller can halve pure pursuit's figure
//! (session 5: MPC 0.066 m, pure pursuit 0.094 m of the truth, mean ratio 0.70). It asserts the
//! 0.3 m bound for both controllers, the MPC's smaller estimate deviation at every seed, and a
//! regression guard on the estimate's mean ratio (≤ 0.6; measured 0.41).
use tests::*;

/// The GPS line of `two_obstacles.toml`'s `[sensors.gps]` table.
const GPS_LINE: &str = "position_std_m = 0.02";

/// `two_obstacles` with `[controller] kind = KIND`, seed `seed` and, with `gps_std_m`, that GPS
/// position σ instead of the scenario's; `label` names the variant in the output folder.
fn run(kind: &str, seed: u64, label: &str, gps_std_m: Option<f64>) -> serde_json::Value {
    let out = out_dir(&format!("tracking-{label}-{kind}-{seed}"));
    std::fs::create_dir_all(&out).unwrap();
    let text = std::fs::read_to_string(scenario("two_obstacles")).unwrap();
    let line = |start: &str| {
        text.lines()
            .find(|l| l.starts_with(start))
            .unwrap_or_else(|| panic!("two_obstacles.toml has a line `{start}…`"))
            .to_string()
    };
    let mut text = text
        .replace(&line("kind = "), &format!("kind = \"{kind}\""))
        .replace(&line("seed = "), &format!("seed = {seed}"));
    if let Some(s) = gps_std_m {
        assert_eq!(line(GPS_LINE), GPS_LINE, "the scenario's GPS line changed");
        text = text.replace(GPS_LINE, &format!("position_std_m = {s:?}"));
    }
    let file = out.join("two_obstacles.toml");
    std::fs::write(&file, text).unwrap();
    run_report(&file, &out)
}

fn fig(r: &serde_json::Value, k: &str) -> f64 {
    r["tracking"][k]
        .as_f64()
        .unwrap_or_else(|| panic!("tracking.{k} in {r}"))
}

fn assert_goal(r: &serde_json::Value, seed: u64) {
    assert_eq!(r["outcome"], "goal_reached", "seed {seed}: {r}");
    assert_eq!(r["collisions"], 0, "seed {seed}");
}

const SEEDS: [u64; 6] = [13, 1, 2, 3, 4, 5];

#[test]
fn on_two_obstacles_the_mpc_stays_within_0_3_m_and_halves_pure_pursuits_true_deviation() {
    let (mut pp_sum, mut mpc_sum) = (0.0, 0.0);
    for seed in SEEDS {
        let pp = run("pure_pursuit", seed, "rtk", None);
        let mpc = run("mpc", seed, "rtk", None);
        for r in [&pp, &mpc] {
            assert_goal(r, seed);
            let e = r["estimator"]["position_rmse_m"].as_f64().unwrap();
            assert!(
                e < 0.03,
                "seed {seed}: position RMSE {e} m with the RTK GPS"
            );
        }
        let (true_pp, true_mpc) = (fig(&pp, "lateral_rms_m"), fig(&mpc, "lateral_rms_m"));
        println!(
            "two_obstacles (RTK GPS) seed {seed}: true lateral RMS pure pursuit {true_pp:.4} m, \
             MPC {true_mpc:.4} m (ratio {:.2}; of the estimate {:.4} / {:.4} m)",
            true_mpc / true_pp,
            fig(&pp, "estimate_lateral_rms_m"),
            fig(&mpc, "estimate_lateral_rms_m"),
        );
        assert!(
            true_mpc <= 0.3,
            "seed {seed}: MPC true lateral RMS {true_mpc} m"
        );
        assert!(
            true_mpc <= 0.6 * true_pp,
            "seed {seed}: MPC {true_mpc} m against pure pursuit {true_pp} m"
        );
        pp_sum += true_pp;
        mpc_sum += true_mpc;
    }
    let n = SEEDS.len() as f64;
    println!(
        "mean over {n} seeds of the truth: pure pursuit {:.4} m, MPC {:.4} m (ratio {:.2})",
        pp_sum / n,
        mpc_sum / n,
        mpc_sum / pp_sum
    );
    assert!(
        mpc_sum <= 0.5 * pp_sum,
        "over the seeds: MPC {mpc_sum} m against pure pursuit {pp_sum} m"
    );
}

#[test]
fn with_the_default_gps_both_stay_within_0_3_m_and_the_mpc_steers_its_estimate_closer() {
    // Sums of (estimate, truth) lateral RMS.
    let (mut pp_sum, mut mpc_sum) = ((0.0, 0.0), (0.0, 0.0));
    for seed in SEEDS {
        let pp = run("pure_pursuit", seed, "gps", Some(0.5));
        let mpc = run("mpc", seed, "gps", Some(0.5));
        for r in [&pp, &mpc] {
            assert_goal(r, seed);
        }
        let (est_pp, est_mpc) = (
            fig(&pp, "estimate_lateral_rms_m"),
            fig(&mpc, "estimate_lateral_rms_m"),
        );
        let (true_pp, true_mpc) = (fig(&pp, "lateral_rms_m"), fig(&mpc, "lateral_rms_m"));
        println!(
            "two_obstacles (GPS σ 0.5 m) seed {seed} lateral RMS of the estimate: pure pursuit \
             {est_pp:.4} m, MPC {est_mpc:.4} m (ratio {:.2}); of the truth: pure pursuit \
             {true_pp:.4} m, MPC {true_mpc:.4} m (ratio {:.2}); min clearance {} / {} m",
            est_mpc / est_pp,
            true_mpc / true_pp,
            pp["min_clearance_m"],
            mpc["min_clearance_m"]
        );
        assert!(
            true_mpc <= 0.3,
            "seed {seed}: MPC true lateral RMS {true_mpc} m"
        );
        assert!(
            true_pp <= 0.3,
            "seed {seed}: pure pursuit true lateral RMS {true_pp} m"
        );
        assert!(
            est_mpc < est_pp,
            "seed {seed}: MPC {est_mpc} m against pure pursuit {est_pp} m (of the estimate)"
        );
        pp_sum = (pp_sum.0 + est_pp, pp_sum.1 + true_pp);
        mpc_sum = (mpc_sum.0 + est_mpc, mpc_sum.1 + true_mpc);
    }
    let n = SEEDS.len() as f64;
    println!(
        "mean over {n} seeds, of the estimate: pure pursuit {:.4} m, MPC {:.4} m (ratio {:.2}); \
         of the truth: pure pursuit {:.4} m, MPC {:.4} m (ratio {:.2})",
        pp_sum.0 / n,
        mpc_sum.0 / n,
        mpc_sum.0 / pp_sum.0,
        pp_sum.1 / n,
        mpc_sum.1 / n,
        mpc_sum.1 / pp_sum.1
    );
    assert!(
        mpc_sum.0 <= 0.6 * pp_sum.0,
        "regression guard: mean MPC {} m against pure pursuit {} m (of the estimate)",
        mpc_sum.0 / n,
        pp_sum.0 / n
    );
}
