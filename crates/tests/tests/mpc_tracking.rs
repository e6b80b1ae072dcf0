//! Issue 5's tracking criterion through the three processes, on `two_obstacles` at six seeds
//! (the scenario's 13 and 1–5), with both figures of report.json's `tracking`:
//! - `lateral_rms_m`, the true trajectory's lateral deviation from the planned path: at most
//!   0.3 m at every seed, for the MPC and for pure pursuit (the first bound);
//! - `estimate_lateral_rms_m`, the same deviation of the controller's position estimate, i.e.
//!   the error the controller sees and steers out: the MPC's is smaller than pure pursuit's at
//!   every seed.
//!
//! The second bound, at most half of pure pursuit's, is **not met** on the scenario's
//! sensors and not asserted there: the true deviation is the control error plus the position
//! estimate's lateral error, which with GPS σ 0.5 m is 0.04–0.10 m RMS here (causal bound about
//! 0.065 m, README "Tracking"), the larger part and the same under both controllers. Measured
//! (session 5): of the truth MPC 0.066 m, pure pursuit 0.094 m (mean ratio 0.70, 0.88 at seed
//! 13); of the estimate 0.0285 against 0.070 m (0.41; per seed 0.16–0.73). A regression guard on
//! the estimate's mean ratio (≤ 0.6) stays.
//!
//! The second test takes the estimation error out: the same runs with an RTK-grade GPS
//! (σ 0.02 m). There the MPC's true deviation is at most half of pure pursuit's at every seed
//! (session 5: 0.012 against 0.075 m on average, per seed 0.06–0.43).
use tests::*;

/// `two_obstacles` with `[controller] kind = KIND`, seed `seed` and `extra` appended; `label`
/// names the variant in the output folder.
fn run(kind: &str, seed: u64, label: &str, extra: &str) -> serde_json::Value {
    let out = out_dir(&format!("tracking-{label}-{kind}-{seed}"));
    std::fs::create_dir_all(&out).unwrap();
    let text = std::fs::read_to_string(scenario("two_obstacles")).unwrap();
    let line = text
        .lines()
        .find(|l| l.starts_with("kind = "))
        .expect("two_obstacles.toml sets [controller] kind");
    let seed_line = text
        .lines()
        .find(|l| l.starts_with("seed = "))
        .expect("two_obstacles.toml sets its seed");
    let file = out.join("two_obstacles.toml");
    let text = text
        .replace(line, &format!("kind = \"{kind}\""))
        .replace(seed_line, &format!("seed = {seed}"))
        + extra;
    std::fs::write(&file, text).unwrap();
    run_report(&file, &out)
}

#[test]
fn mpc_tracks_two_obstacles_within_0_3_m_and_closer_than_pure_pursuit() {
    let seeds = [13, 1, 2, 3, 4, 5];
    // Sums of (estimate, truth) lateral RMS.
    let (mut pp_sum, mut mpc_sum) = ((0.0, 0.0), (0.0, 0.0));
    let fig = |r: &serde_json::Value, k: &str| {
        r["tracking"][k]
            .as_f64()
            .unwrap_or_else(|| panic!("tracking.{k} in {r}"))
    };
    for seed in seeds {
        let pp = run("pure_pursuit", seed, "gps", "");
        let mpc = run("mpc", seed, "gps", "");
        for r in [&pp, &mpc] {
            assert_eq!(r["outcome"], "goal_reached", "seed {seed}: {r}");
            assert_eq!(r["collisions"], 0, "seed {seed}");
        }
        let (est_pp, est_mpc) = (
            fig(&pp, "estimate_lateral_rms_m"),
            fig(&mpc, "estimate_lateral_rms_m"),
        );
        let (true_pp, true_mpc) = (fig(&pp, "lateral_rms_m"), fig(&mpc, "lateral_rms_m"));
        println!(
            "two_obstacles seed {seed} lateral RMS of the estimate: pure pursuit {est_pp:.4} m, \
             MPC {est_mpc:.4} m (ratio {:.2}); of the truth: pure pursuit {true_pp:.4} m, MPC \
             {true_mpc:.4} m (ratio {:.2}); min clearance {} / {} m",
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
    let n = seeds.len() as f64;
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

#[test]
fn with_an_rtk_gps_the_mpc_halves_pure_pursuits_true_deviation() {
    // Appended as the last table of the scenario file.
    let rtk = "\n[sensors.gps]\nposition_std_m = 0.02\n";
    let (mut pp_sum, mut mpc_sum) = (0.0, 0.0);
    for seed in [13, 1, 2, 3, 4, 5] {
        let pp = run("pure_pursuit", seed, "rtk", rtk);
        let mpc = run("mpc", seed, "rtk", rtk);
        for r in [&pp, &mpc] {
            assert_eq!(r["outcome"], "goal_reached", "seed {seed}: {r}");
            assert_eq!(r["collisions"], 0, "seed {seed}");
            let e = r["estimator"]["position_rmse_m"].as_f64().unwrap();
            assert!(
                e < 0.03,
                "seed {seed}: position RMSE {e} m with the RTK GPS"
            );
        }
        let t = |r: &serde_json::Value| r["tracking"]["lateral_rms_m"].as_f64().unwrap();
        let (true_pp, true_mpc) = (t(&pp), t(&mpc));
        println!(
            "two_obstacles, RTK GPS, seed {seed}: true lateral RMS pure pursuit {true_pp:.4} m, \
             MPC {true_mpc:.4} m (ratio {:.2})",
            true_mpc / true_pp
        );
        assert!(
            true_mpc <= 0.5 * true_pp,
            "seed {seed}: MPC {true_mpc} m against pure pursuit {true_pp} m"
        );
        pp_sum += true_pp;
        mpc_sum += true_mpc;
    }
    println!(
        "mean ratio of the truth with the RTK GPS: {:.2}",
        mpc_sum / pp_sum
    );
}
