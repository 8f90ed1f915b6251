//! The shipped scenarios (`scenarios/`, `full` fidelity) and their `ideal` variants (the same
//! files with `fidelity = "ideal"`): each one's expected outcome from SCENARIOS.md, asserted on
//! its summary, and the safety requirement of every run with its CBFs on (barrier values
//! non-negative over the whole run, no contact with an obstacle). Tests named `full_*` run the
//! files as shipped; the others run the `ideal` variant.
//!
//! Each scenario runs once per test binary and is shared by its tests. A test that the current
//! planner does not pass is `#[ignore]`d with the measured reason (docs/scenarios.md; none is
//! since session 9); run such tests with `cargo test -p loco-manip-app --test scenarios --
//! --ignored`.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, OnceLock};

use loco_manip_app::closed_loop::{run_scenario, RunLog, RunOptions};
use loco_manip_app::scenario::{load_scenario, Fidelity};

fn scenario_path(file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(file)
}

/// One lazily computed run per scenario file.
type RunCache = Mutex<HashMap<String, Arc<OnceLock<Arc<RunLog>>>>>;

/// Runs `file` at `fidelity` once (per test binary) and returns its log.
fn run_at(file: &str, fidelity: Fidelity) -> Arc<RunLog> {
    static CACHE: OnceLock<RunCache> = OnceLock::new();
    let cell = {
        let mut map = CACHE.get_or_init(Default::default).lock().unwrap();
        map.entry(format!("{file}:{fidelity:?}"))
            .or_default()
            .clone()
    };
    cell.get_or_init(|| {
        let mut scenario = load_scenario(scenario_path(file)).expect("shipped scenario is valid");
        assert_eq!(
            scenario.fidelity,
            Fidelity::Full,
            "{file}: shipped at full fidelity"
        );
        scenario.fidelity = fidelity;
        Arc::new(run_scenario(&scenario, RunOptions::default()).expect("scenario runs"))
    })
    .clone()
}

/// Eight runs of `file` at `fidelity`, seeds 0-7, each with 1 mm / 2 mrad estimate noise, four
/// at a time on two threads.
fn noisy_runs(file: &str, fidelity: Fidelity) -> Vec<RunLog> {
    noisy_runs_with(file, fidelity, |_| {})
}

/// [`noisy_runs`] of the scenario as `change` leaves it.
fn noisy_runs_with(
    file: &str,
    fidelity: Fidelity,
    change: impl FnOnce(&mut loco_manip_app::scenario::Scenario),
) -> Vec<RunLog> {
    noisy_runs_of_seeds(file, fidelity, 8, change)
}

/// `count` noisy runs (seeds `0..count`) of the scenario as `change` leaves it, half on each of
/// two threads.
fn noisy_runs_of_seeds(
    file: &str,
    fidelity: Fidelity,
    count: u64,
    change: impl FnOnce(&mut loco_manip_app::scenario::Scenario),
) -> Vec<RunLog> {
    let mut base = load_scenario(scenario_path(file)).expect("valid");
    base.fidelity = fidelity;
    change(&mut base);
    let seeds: Vec<u64> = (0..count).collect();
    std::thread::scope(|scope| {
        let handles: Vec<_> = seeds
            .chunks(seeds.len().div_ceil(2).max(1))
            .map(|chunk| {
                let base = base.clone();
                scope.spawn(move || {
                    chunk
                        .iter()
                        .map(|&seed| {
                            let mut s = base.clone();
                            s.seed = seed;
                            s.sim.position_noise_std_m = 0.001;
                            s.sim.yaw_noise_std_rad = 0.002;
                            run_scenario(&s, RunOptions::default()).expect("runs")
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap())
            .collect()
    })
}

/// The `ideal` variant of `file`.
fn run(file: &str) -> Arc<RunLog> {
    run_at(file, Fidelity::Ideal)
}

/// `file` as shipped (`full` fidelity).
fn run_full(file: &str) -> Arc<RunLog> {
    run_at(file, Fidelity::Full)
}

/// The safety requirement: barriers of the object and of every robot non-negative over the
/// whole run, and no contact with an obstacle.
fn assert_safe(file: &str) {
    assert_log_safe(file, &run(file));
}

fn assert_log_safe(file: &str, log: &RunLog) {
    let s = &log.summary;
    assert!(
        s.min_barrier_object_m >= 0.0,
        "{file}: object barrier {:.3} m",
        s.min_barrier_object_m
    );
    for (i, b) in s.min_barrier_robots_m.iter().enumerate() {
        assert!(*b >= 0.0, "{file}: robot {i} barrier {b:.3} m");
    }
    assert_eq!(s.collisions.object_obstacle, 0, "{file}: object contacts");
    assert_eq!(s.collisions.robot_obstacle, 0, "{file}: robot contacts");
}

/// Safety at `full` fidelity: no contact of the object or any robot with an obstacle, every
/// exact clearance positive over the whole run.
fn assert_physically_safe(file: &str, log: &RunLog) {
    let s = &log.summary;
    assert_eq!(s.collisions.object_obstacle, 0, "{file}: object contacts");
    assert_eq!(s.collisions.robot_obstacle, 0, "{file}: robot contacts");
    assert!(
        s.min_clearance_object_m > 0.0,
        "{file}: object clearance {}",
        s.min_clearance_object_m
    );
    for (i, c) in s.min_clearance_robots_m.iter().enumerate() {
        assert!(*c > 0.0, "{file}: robot {i} clearance {c:.3} m");
    }
}

/// Asserts that `file`'s run reached the goal, reporting the final position and yaw errors
/// (most misses end at the goal position outside the yaw tolerance).
fn assert_reached(file: &str, log: &RunLog) {
    let s = &log.summary;
    assert!(
        s.reached_goal,
        "{file}: final error {:.2} m, yaw {:.2} rad",
        s.final_position_error_m, s.final_yaw_error_rad
    );
}

/// How many of `n` noisy runs must reach the goal when each reaches it with probability `rate`:
/// the largest `k` with P(fewer than `k` of `n` reach) <= 2 % under the binomial law.
///
/// The runs are deterministic per seed on one build, but whether an end-game stops just inside
/// or just outside the 0.1 m / 0.1 rad tolerance flips with the round-off of unrelated changes
/// (docs/scenarios.md), so a seed's outcome behaves like a draw at the scenario's rate. Each
/// test states the rate measured in the 16-seed noisy studies of docs/scenarios.md (pooled
/// over the studies it names); an unrelated change then fails it at most once in fifty (the
/// suite's fourteen reach assertions together about once in seven), and a fall of the rate to
/// 75 % is caught with probability 63 % (8 runs, at least 7), 32 % (at least 6), 11 % (at
/// least 5) or 60 % (16 runs, at least 13).
fn least_reached(n: usize, rate: f64) -> usize {
    assert!(rate > 0.0 && rate < 1.0, "a rate in (0, 1), got {rate}");
    // P(X = i) for i = 0..=n, from P(X = 0) = (1 - rate)^n upwards.
    let mut pmf = vec![(1.0 - rate).powi(n as i32); n + 1];
    for i in 1..=n {
        pmf[i] = pmf[i - 1] * (n - i + 1) as f64 / i as f64 * rate / (1.0 - rate);
    }
    let mut below = 0.0; // P(X < k)
    let mut k = 0;
    for (i, p) in pmf.iter().enumerate() {
        if below <= 0.02 {
            k = i;
        }
        below += p;
    }
    k
}

/// The thresholds against values computed by hand (`sum_{i<k} C(n,i) p^i (1-p)^(n-i)`).
#[test]
fn reach_thresholds_follow_the_binomial_law() {
    // 8 at 0.99: P(< 7) = 0.0027, P(< 8) = 0.077.
    assert_eq!(least_reached(8, 0.99), 7);
    assert_eq!(least_reached(8, 0.98), 7);
    // 8 at 0.94: P(< 6) = 0.0096, P(< 7) = 0.079.
    assert_eq!(least_reached(8, 0.94), 6);
    // 8 at 0.875: P(< 5) = 0.011, P(< 6) = 0.067.
    assert_eq!(least_reached(8, 0.875), 5);
    // 16 at 0.94: P(< 13) = 0.013, P(< 14) = 0.067.
    assert_eq!(least_reached(16, 0.94), 13);
}

/// The ideal-fidelity rate of Fig. 5, Fig. 7, Fig. 10 and the team of four: each reached the
/// goal in all 48 runs of session 23's three ideal sweeps (docs/scenarios.md, session 23; the
/// misses were all Fig. 6 and hardware end-games), taken as 48 of 49 (one miss assumed where
/// none was seen).
const IDEAL_RATE: f64 = 48.0 / 49.0;

/// The ideal-fidelity rate of the Fig. 6 configurations: session 23's three sweeps, a 15, 14,
/// 14 and b 14, 16, 15 of 16: 88 of 96.
const IDEAL_FIG6_RATE: f64 = 88.0 / 96.0;

/// The full-fidelity rate of the scenarios without a measured rate of their own: the studies of
/// sessions 10 (seeds 0-31), 26 and 29 (seeds 0-15; docs/scenarios.md): 445 of 448.
const FULL_RATE: f64 = 445.0 / 448.0;

/// The noisy runs `logs` of a scenario whose runs reach the goal at `rate` (measured):
/// at least [`least_reached`] of them did.
fn assert_reach_rate(logs: &[RunLog], rate: f64) {
    assert_most_reach(logs, least_reached(logs.len(), rate));
}

/// At least `at_least` of the noisy runs `logs` reached the goal; prints the count and every
/// run's final position and yaw errors.
fn assert_most_reach(logs: &[RunLog], at_least: usize) {
    let errors: Vec<(f64, f64)> = logs
        .iter()
        .map(|l| {
            (
                l.summary.final_position_error_m,
                l.summary.final_yaw_error_rad,
            )
        })
        .collect();
    let reached = logs.iter().filter(|l| l.summary.reached_goal).count();
    eprintln!(
        "{reached} of {} reached; final errors (m, rad) {errors:.3?}",
        logs.len()
    );
    assert!(
        reached >= at_least,
        "{reached} of {} reached (at least {at_least} expected); final errors (m, rad) {errors:.3?}",
        logs.len()
    );
}

/// Largest signed distance of the object's path from the straight line start -> goal, to the
/// left (positive) and to the right (negative) of the direction of travel.
fn path_sides(log: &RunLog) -> (f64, f64) {
    let (a, b) = (log.start, log.goal);
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len = dx.hypot(dy);
    let side = |p: [f64; 3]| (dx * (p[1] - a[1]) - dy * (p[0] - a[0])) / len;
    let left = log
        .ticks
        .iter()
        .map(|t| side(t.q))
        .fold(f64::NEG_INFINITY, f64::max);
    let right = log
        .ticks
        .iter()
        .map(|t| side(t.q))
        .fold(f64::INFINITY, f64::min);
    (left, right)
}

/// Whether one deterministic run ends inside the 0.1 rad yaw tolerance flips with round-off
/// (the noise-free run reached at 21.3 s with one build and ended 0.01 m off but outside the
/// yaw tolerance with the next), so the claim is tested over eight noisy runs at the
/// ideal rate ([`IDEAL_RATE`], at least seven): measured 8 of 8 reach (6 of 8 before the rest
/// damping and position hold of session 5). The object's barrier holds in every run.
#[test]
fn fig5_adaptive_reaches_the_goal() {
    let logs = noisy_runs("paper_fig5_adaptive.toml", Fidelity::Ideal);
    assert_reach_rate(&logs, IDEAL_RATE);
    let reached: Vec<&RunLog> = logs.iter().filter(|l| l.summary.reached_goal).collect();
    for l in &logs {
        assert_eq!(l.summary.collisions.object_obstacle, 0);
        assert!(l.summary.min_barrier_object_m >= 0.0);
    }
    // The friction estimate is what moved it: on arrival (the first tick inside the position
    // tolerance) the total estimated friction force is within a factor of two of the true
    // mu m g = 31.4 N. (Later, while the planner turns the box to the goal yaw, the estimate
    // can wind up: docs/adaptation.md.)
    for l in reached {
        let arrival = l
            .ticks
            .iter()
            .find(|t| (t.q[0] - l.goal[0]).hypot(t.q[1] - l.goal[1]) <= l.goal_tolerance_m)
            .expect("a reaching run arrives");
        let f = arrival.psi_hat[4].hypot(arrival.psi_hat[5]);
        assert!(
            f > 15.0 && f < 63.0,
            "friction estimate on arrival {f:.1} N"
        );
    }
}

#[test]
fn fig5_nonadaptive_stalls() {
    let log = run("paper_fig5_nonadaptive.toml");
    let s = &log.summary;
    assert!(!s.reached_goal);
    // It never breaks free: less than 0.2 m travelled from the start.
    assert!(s.path_length_m < 0.2, "moved {:.2} m", s.path_length_m);
    assert!(s.psi_hat_final.iter().all(|&p| p == 0.0));
}

#[test]
fn fig6_configurations_go_round_opposite_sides() {
    let a = run("paper_fig6_config_a.toml");
    let b = run("paper_fig6_config_b.toml");
    let (left_a, right_a) = path_sides(&a);
    let (left_b, right_b) = path_sides(&b);
    assert!(
        left_a > 0.5 && right_a > -0.2,
        "config a: left {left_a:.2} m, right {right_a:.2} m"
    );
    assert!(
        right_b < -0.5 && left_b < 0.2,
        "config b: left {left_b:.2} m, right {right_b:.2} m"
    );
}

/// Both Fig. 6 configurations reach the goal (deterministic ideal runs). Ignored until session
/// 9 (config b ended 0.08 m and 0.12 rad off); passing since the CLF weighs 0.2 at the goal
/// (docs/adaptation.md, "The CLF at the goal").
#[test]
fn fig6_configurations_reach_the_goal() {
    // Whether one deterministic ideal run ends inside the 0.1 m / 0.1 rad tolerance flips
    // with small changes of the approach: the two pushers cannot pull, so an overshoot past
    // the goal is not undone (session 23's frozen CLF scale turned configuration b's run from
    // "reached at 27.5 s" into "ends 0.82 m off" after an overshoot of 0.1 m). So the claim is
    // tested over eight noisy runs (1 mm / 2 mrad, seeds 0-7) of each, at the rate of
    // session 23's sweeps of seeds 0-15 ([`IDEAL_FIG6_RATE`], 88 of 96: at least five of
    // eight); 8 and 8 of seeds 0-7 in session 30.
    for file in ["paper_fig6_config_a.toml", "paper_fig6_config_b.toml"] {
        let logs = noisy_runs(file, Fidelity::Ideal);
        assert_reach_rate(&logs, IDEAL_FIG6_RATE);
    }
}

#[test]
fn fig7_with_robot_cbfs_no_robot_touches_an_obstacle() {
    let log = run("paper_fig7_robot_cbf.toml");
    let s = &log.summary;
    assert_eq!(s.collisions.robot_obstacle, 0);
    assert!(
        s.min_clearance_robots_m.iter().all(|&c| c > 0.0),
        "{:?}",
        s.min_clearance_robots_m
    );
}

#[test]
fn fig7_with_robot_cbfs_reaches_the_goal() {
    let file = "paper_fig7_robot_cbf.toml";
    assert_reached(file, &run(file));
}

/// With SPEC 3.5's per-axis friction estimates (the session-6 default) and the force weight
/// halved (`planner.r_force = 0.005`, the contact speeds keeping `r`) the Fig. 7 object reaches
/// the goal in most noisy ideal runs, tested at the rate 14 of 16 measured over seeds 0-15
/// (at least five of eight; 7 of 8 on seeds 0-7), against 0 of 8
/// with the full weight (docs/adaptation.md, "Stopping short"). Today's default, one friction
/// magnitude, reaches without the halved weight (`fig7_with_robot_cbfs_reaches_the_goal`).
#[test]
fn fig7_reaches_the_goal_with_a_halved_force_weight() {
    let logs = noisy_runs_with("paper_fig7_robot_cbf.toml", Fidelity::Ideal, |s| {
        s.planner.isotropic_friction = false;
        s.planner.r_force = Some(0.005)
    });
    assert_reach_rate(&logs, 14.0 / 16.0);
}

/// With one sliding-friction magnitude for both axes (`planner.isotropic_friction`, the
/// default since session 7) the Fig. 6 configurations and Fig. 7 reach the goal at ideal
/// fidelity, where SPEC 3.5's per-axis estimates stalled at a barrier or stopped short:
/// measured 8 of 8 noisy runs each (3, 1 and 0 of 8 per axis), no obstacle contact in any, the
/// object's barrier at least 0.05 m (docs/adaptation.md, "One friction magnitude"; least over
/// the 24 runs 0.139 m in session 30).
#[test]
fn ideal_runs_reach_the_goal_safely_with_one_friction_magnitude() {
    for file in [
        "paper_fig6_config_a.toml",
        "paper_fig6_config_b.toml",
        "paper_fig7_robot_cbf.toml",
    ] {
        let logs = noisy_runs_with(file, Fidelity::Ideal, |s| {
            s.planner.isotropic_friction = true
        });
        eprint!("{file}: ");
        // Configurations a and b at the rate of `fig6_configurations_reach_the_goal`.
        let rate = if file.starts_with("paper_fig6") {
            IDEAL_FIG6_RATE
        } else {
            IDEAL_RATE
        };
        assert_reach_rate(&logs, rate);
        let least = logs
            .iter()
            .map(|l| l.summary.min_barrier_object_m)
            .fold(f64::INFINITY, f64::min);
        eprintln!("{file}: least object barrier {least:.3} m");
        for l in &logs {
            let s = &l.summary;
            assert_eq!(s.collisions.object_obstacle, 0, "{file}: object contacts");
            assert_eq!(s.collisions.robot_obstacle, 0, "{file}: robot contacts");
            assert!(
                s.min_barrier_object_m >= 0.05,
                "{file}: object barrier {:.3} m",
                s.min_barrier_object_m
            );
        }
    }
}

#[test]
fn fig7_without_robot_cbfs_a_robot_hits_while_the_object_stays_clear() {
    let log = run("paper_fig7_no_robot_cbf.toml");
    let s = &log.summary;
    assert!(s.collisions.robot_obstacle >= 1);
    assert!(
        s.min_clearance_robots_m[1] < 0.0,
        "the -y robot overlapped the obstacle"
    );
    assert_eq!(s.collisions.object_obstacle, 0);
    assert!(s.min_clearance_object_m > 0.0);
}

/// Among the walking people every clearance stays positive, and the goal is reached. Whether a
/// single run ends inside the yaw tolerance flips with the noise, so both are tested over eight
/// noisy runs: all eight must keep every clearance positive, and the goal is tested at the
/// ideal rate ([`IDEAL_RATE`], at least seven; measured 8 of 8 in session 30, six with
/// earlier builds).
#[test]
fn fig10_every_clearance_stays_positive_among_walking_people() {
    let logs = noisy_runs("paper_fig10_dynamic.toml", Fidelity::Ideal);
    for (seed, l) in logs.iter().enumerate() {
        let s = &l.summary;
        assert!(
            s.min_clearance_object_m > 0.0,
            "seed {seed}: object {:.3}",
            s.min_clearance_object_m
        );
        assert!(
            s.min_clearance_robots_m.iter().all(|&c| c > 0.0),
            "seed {seed}: {:?}",
            s.min_clearance_robots_m
        );
    }
    assert_reach_rate(&logs, IDEAL_RATE);
}

/// The hardware experiment (Sec. 7.2) succeeds: tested over eight noisy runs at ideal fidelity
/// (tested at the rate of session 23's three sweeps of seeds 0-15, 15, 14 and 15 of 16: 44 of
/// 48, at least five of eight; 8 of 8 in session 30 and with the session-9 build, 5 of 8 with
/// session 5's, 10 of 16 before the CLF weighed less at the goal); the object
/// never touches the obstacle. The robots' barriers are `hardware_is_safe`'s business.
#[test]
fn hardware_experiment_succeeds() {
    let logs = noisy_runs("paper_hardware.toml", Fidelity::Ideal);
    for (seed, l) in logs.iter().enumerate() {
        assert_eq!(
            l.summary.collisions.object_obstacle, 0,
            "seed {seed}: object contact"
        );
    }
    assert_reach_rate(&logs, 44.0 / 48.0);
}

#[test]
fn hardware_without_robot_cbfs_the_aliengo_hits_the_obstacle() {
    let log = run("paper_hardware_no_robot_cbf.toml");
    let s = &log.summary;
    assert!(
        s.min_clearance_robots_m[1] < 0.0,
        "the Aliengo overlapped the obstacle"
    );
    assert!(s.min_clearance_object_m > 0.0);
}

/// The team of four reaches the goal: over eight noisy runs at ideal fidelity, at the
/// ideal rate ([`IDEAL_RATE`], at least seven; measured 8 of 8 with the session-5 build; the
/// deterministic run, without noise, stalls between two barrier circles 4.9 m from the goal).
#[test]
fn team_of_four_reaches_the_goal() {
    let logs = noisy_runs("team_of_four.toml", Fidelity::Ideal);
    assert_reach_rate(&logs, IDEAL_RATE);
}

// Safety of every run with its CBFs on.

#[test]
fn fig5_adaptive_is_safe() {
    assert_safe("paper_fig5_adaptive.toml");
}

#[test]
fn fig5_nonadaptive_is_safe() {
    assert_safe("paper_fig5_nonadaptive.toml");
}

#[test]
fn fig7_robot_cbf_is_safe() {
    assert_safe("paper_fig7_robot_cbf.toml");
}

#[test]
fn fig10_is_safe() {
    assert_safe("paper_fig10_dynamic.toml");
}

/// The object never touches an obstacle in either configuration.
#[test]
fn fig6_objects_never_touch_an_obstacle() {
    for file in ["paper_fig6_config_a.toml", "paper_fig6_config_b.toml"] {
        let s = &run(file).summary;
        assert_eq!(s.collisions.object_obstacle, 0, "{file}: object contacts");
        assert!(
            s.min_clearance_object_m > 0.0,
            "{file}: object clearance {:.3} m",
            s.min_clearance_object_m
        );
    }
}

#[test]
fn fig6_runs_are_physically_safe() {
    for file in ["paper_fig6_config_a.toml", "paper_fig6_config_b.toml"] {
        assert_physically_safe(file, &run(file));
    }
}

#[test]
fn fig6_runs_are_safe() {
    assert_safe("paper_fig6_config_a.toml");
    assert_safe("paper_fig6_config_b.toml");
}

/// Every barrier of the deterministic ideal hardware run stays non-negative. Ignored until
/// session 9 (the Aliengo's relaxed barrier dipped to -0.005 m, no contact); passing since the
/// planner's barriers are tightened by 0.02 m (docs/safety.md).
#[test]
fn hardware_is_safe() {
    assert_safe("paper_hardware.toml");
}

#[test]
fn team_of_four_is_safe() {
    assert_safe("team_of_four.toml");
}

// ---- Full fidelity: the robots walk with their own MPCs and push through their pads. ----

/// Fig. 5 at full fidelity, with adaptation: whether one deterministic run ends inside the
/// 0.1 m / 0.1 rad tolerance flips with round-off-level changes (it ends 0.03-0.15 m from the
/// goal), so the claim is tested over eight noisy runs (1 mm / 2 mrad, seeds 0-7) at the
/// pooled full-fidelity rate ([`FULL_RATE`], at least seven; measured 4 of 8 with the
/// 15-state IPM build, 6 of 8 at the end of session 4, 8 of 8 since session 5's end-game
/// remedies), with no obstacle contact in any.
#[test]
fn full_fig5_adaptive_reaches_the_goal_in_noisy_runs() {
    let logs = noisy_runs("paper_fig5_adaptive.toml", Fidelity::Full);
    assert_reach_rate(&logs, FULL_RATE);
    for s in logs.iter().map(|l| &l.summary) {
        assert_eq!(
            s.collisions.object_obstacle + s.collisions.robot_obstacle,
            0
        );
        assert!(s.min_clearance_object_m > 0.0);
        assert!(s.min_clearance_robots_m.iter().all(|c| *c > 0.0));
    }
}

/// The deterministic Fig. 5 run at full fidelity: physically safe, its MPCs never fail and no
/// robot falls (whether it ends inside the tolerance is the noisy test's business).
#[test]
fn full_fig5_adaptive_is_safe() {
    let file = "paper_fig5_adaptive.toml";
    let log = run_full(file);
    let s = &log.summary;
    assert_eq!(s.fidelity, "full");
    assert!(
        s.final_position_error_m < 0.25,
        "ended {:.2} m from the goal",
        s.final_position_error_m
    );
    assert!(s.robot_mpc.solves > 0 && s.robot_mpc.failures == 0);
    assert_eq!(s.robot_mpc.robots_fallen, 0);
    assert_physically_safe(file, &log);
    // The planner's barriers hold for its own plan; the walking robots' true trunks stray from
    // the planned positions by their tracking error, so only the object's barrier is asserted.
    assert!(
        s.min_barrier_object_m >= 0.0,
        "object barrier {:.3} m",
        s.min_barrier_object_m
    );
}

#[test]
fn full_fig5_nonadaptive_stalls() {
    let log = run_full("paper_fig5_nonadaptive.toml");
    let s = &log.summary;
    assert!(!s.reached_goal);
    assert!(s.path_length_m < 0.5, "moved {:.2} m", s.path_length_m);
}

#[test]
fn full_fig6_configurations_go_round_opposite_sides() {
    let a = run_full("paper_fig6_config_a.toml");
    let b = run_full("paper_fig6_config_b.toml");
    let (la, ra) = path_sides(&a);
    let (lb, rb) = path_sides(&b);
    // As at ideal fidelity: configuration a left of the straight line, b right of it, each
    // by more than half a metre (swapped sides would be a changed outcome, not the same one).
    assert!(
        la > 0.5 && ra > -0.2,
        "config a: left {la:.2} m, right {ra:.2} m"
    );
    assert!(
        rb < -0.5 && lb < 0.2,
        "config b: left {lb:.2} m, right {rb:.2} m"
    );
}

#[test]
fn full_fig7_with_robot_cbfs_no_robot_touches_an_obstacle() {
    let log = run_full("paper_fig7_robot_cbf.toml");
    let s = &log.summary;
    assert_eq!(s.collisions.robot_obstacle, 0);
    assert!(
        s.min_clearance_robots_m.iter().all(|c| *c > 0.0),
        "{:?}",
        s.min_clearance_robots_m
    );
    assert_eq!(s.collisions.object_obstacle, 0);
}

#[test]
fn full_fig7_without_robot_cbfs_a_robot_hits_while_the_object_stays_clear() {
    let log = run_full("paper_fig7_no_robot_cbf.toml");
    let s = &log.summary;
    assert!(s.collisions.robot_obstacle > 0, "no robot contact");
    assert!(s.min_clearance_object_m > 0.0);
    assert_eq!(s.collisions.object_obstacle, 0);
}

#[test]
fn full_fig10_every_clearance_stays_positive_among_walking_people() {
    let log = run_full("paper_fig10_dynamic.toml");
    let s = &log.summary;
    assert!(s.min_clearance_object_m > 0.0);
    assert!(
        s.min_clearance_robots_m.iter().all(|c| *c > 0.0),
        "{:?}",
        s.min_clearance_robots_m
    );
    assert_eq!(
        s.collisions.object_obstacle + s.collisions.robot_obstacle,
        0
    );
}

/// The hardware experiment as shipped: the goal is reached with no contact (session 8 build;
/// `full_hardware_reaches_the_goal_safely_in_noisy_runs` is the statistical claim).
#[test]
fn full_hardware_experiment_succeeds() {
    let file = "paper_hardware.toml";
    let log = run_full(file);
    assert_reached(file, &log);
    assert_physically_safe(file, &log);
}

/// The hardware experiment over sixteen noisy runs at full fidelity (seeds 0-15): every run
/// physically safe, and at least 13 reach the goal.
///
/// The rate this claims is the one measured over seeds 0-47: 45 of 48 with the session-16
/// build, 46 of 48 with session 17's. The misses stop just outside the tolerance with the
/// object past the goal where neither robot can push it back (docs/scenarios.md). Until session
/// 17 this test took seeds 0-7 and asked for 7: at a 94 % rate that fails about once in twelve
/// unrelated changes (session 17's build: 6 of 8, seeds 1 and 7). Sixteen runs at 13 fail a
/// 94 % scenario about once in seventy (0.4 % at 96 %) and still catch a fall to 75 % six times
/// in ten.
/// Earlier: 16 of 16 over seeds 0-15 with the session-9 build, 13 of 16 with session 8's, 2 of
/// 16 before the robots' footprints were kept apart (docs/adaptation.md).
#[test]
fn full_hardware_reaches_the_goal_safely_in_noisy_runs() {
    let file = "paper_hardware.toml";
    let logs = noisy_runs_of_seeds(file, Fidelity::Full, 16, |_| {});
    for l in &logs {
        assert_physically_safe(file, l);
    }
    assert_reach_rate(&logs, 46.0 / 48.0);
}

#[test]
fn full_hardware_without_robot_cbfs_the_aliengo_hits_the_obstacle() {
    let log = run_full("paper_hardware_no_robot_cbf.toml");
    let s = &log.summary;
    // Robot 1 is the Aliengo.
    assert!(
        s.min_clearance_robots_m[1] < 0.0,
        "{:?}",
        s.min_clearance_robots_m
    );
    assert!(s.collisions.robot_obstacle > 0);
}

/// The team of four at full fidelity, over eight noisy runs: every run physically safe (no
/// contact, positive clearances), and most reach the goal, at the pooled full-fidelity rate
/// ([`FULL_RATE`], at least seven; measured with the session-5 build: 7 of 8, since the
/// session-8 build 8 of 8; the deterministic run reaches too).
#[test]
fn full_team_of_four_reaches_the_goal_safely_in_noisy_runs() {
    let file = "team_of_four.toml";
    let logs = noisy_runs(file, Fidelity::Full);
    for l in &logs {
        assert_physically_safe(file, l);
    }
    assert_reach_rate(&logs, FULL_RATE);
}
