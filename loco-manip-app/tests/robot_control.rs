//! The loco-manipulation controller on the `full`-fidelity trunk (issue: quadruped MPC):
//! standing still, walking at a commanded speed, leaning into a push, and the QP's solutions
//! checked for feasibility and optimality against a feasible reference point.

use loco_manip_app::controller::gait::GaitKind;
use loco_manip_app::controller::robot::{ControllerSettings, TrunkCommand, TrunkState};
use loco_manip_app::controller::srb::FEET;
use loco_manip_app::controller::{ClarabelCondensed, ClarabelSparse, ForceSolver};
use loco_manip_app::q1::q1_problem;
use loco_manip_app::robots::{RobotKind, RobotModel};
use loco_manip_app::sim::quadruped::Quadruped;
use loco_manip_app::sim::robot_contact::{face_contact, FaceContactSettings, WorldFace};
use loco_manip_app::sim::trunk::PointForce;

const DT: f64 = 0.001;

struct Track {
    max_height_err: f64,
    max_tilt: f64,
    failures: usize,
}

/// Runs `robot` for `seconds` under `cmd_at(t, state)`, with `push` (N, world x) acting on its
/// front; returns the extremes after `settle` seconds and the final state.
fn run(
    kind: RobotKind,
    gait: GaitKind,
    seconds: f64,
    settle: f64,
    push: f64,
    cmd_at: impl Fn(f64) -> TrunkCommand,
) -> (Track, TrunkState, Vec<(f64, TrunkState)>) {
    let robot = RobotModel::of(kind);
    let mut settings = ControllerSettings::for_robot(kind);
    settings = settings.with_gait(gait);
    let mut q = Quadruped::new(robot, settings, [0.0, 0.0, 0.0], 0.8, DT, None);
    let mut track = Track {
        max_height_err: 0.0,
        max_tilt: 0.0,
        failures: 0,
    };
    let mut samples = Vec::new();
    let steps = (seconds / DT).round() as usize;
    for i in 0..steps {
        let t = i as f64 * DT;
        let s = q.state();
        let front = q.front();
        let ext = [PointForce {
            point: [front[0], front[1], s.position[2]],
            force: [-push, 0.0, 0.0],
        }];
        let cmd = cmd_at(t);
        if let Some(Err(_)) = q.step(t, DT, &s, &cmd, &ext) {
            track.failures += 1;
        }
        if t >= settle {
            let s = q.state();
            track.max_height_err = track
                .max_height_err
                .max((s.position[2] - robot.nominal_height_m).abs());
            track.max_tilt = track.max_tilt.max(s.rpy[0].abs()).max(s.rpy[1].abs());
        }
        if i % 100 == 0 {
            samples.push((t, q.state()));
        }
        assert!(!q.fallen(), "{kind:?} fell at t = {t}");
    }
    (track, q.state(), samples)
}

#[test]
fn standing_robot_holds_height_and_attitude() {
    for kind in [RobotKind::A1, RobotKind::Aliengo, RobotKind::Go1] {
        let (track, end, _) = run(kind, GaitKind::Stand, 10.0, 0.0, 0.0, |_| {
            TrunkCommand::default()
        });
        eprintln!(
            "{kind:?} stand: height err {:.2e} m, tilt {:.2e} rad, drift {:.2e} m",
            track.max_height_err,
            track.max_tilt,
            end.position[0].hypot(end.position[1])
        );
        assert_eq!(track.failures, 0);
        assert!(
            track.max_height_err < 3e-3,
            "{kind:?}: height error {}",
            track.max_height_err
        );
        assert!(track.max_tilt < 3e-3, "{kind:?}: tilt {}", track.max_tilt);
        assert!(end.position[0].hypot(end.position[1]) < 3e-3);
    }
}

/// Standing, kicked sideways and into a roll: back within millimetres and milliradians.
#[test]
fn standing_robot_recovers_from_a_kick() {
    for kind in [RobotKind::A1, RobotKind::Aliengo, RobotKind::Go1] {
        let robot = RobotModel::of(kind);
        let settings = ControllerSettings::for_robot(kind).with_gait(GaitKind::Stand);
        let mut q = Quadruped::new(robot, settings, [0.0, 0.0, 0.0], 0.8, DT, None);
        q.kick([0.0, 0.2, 0.0], [0.5, 0.0, 0.3]);
        let mut worst = (0.0f64, 0.0f64);
        for i in 0..5000 {
            let t = i as f64 * DT;
            let s = q.state();
            q.step(t, DT, &s, &TrunkCommand::default(), &[]);
            assert!(!q.fallen());
            if t >= 3.0 {
                let s = q.state();
                worst.0 = worst.0.max((s.position[2] - robot.nominal_height_m).abs());
                worst.1 = worst
                    .1
                    .max(s.rpy[0].abs())
                    .max(s.rpy[1].abs())
                    .max(s.rpy[2].abs());
            }
        }
        let s = q.state();
        eprintln!(
            "{kind:?} kicked: after 3 s height err {:.1e} m, attitude err {:.1e} rad, at y = {:.3}",
            worst.0, worst.1, s.position[1]
        );
        assert!(worst.0 < 3e-3, "{kind:?}: height error {}", worst.0);
        assert!(worst.1 < 3e-3, "{kind:?}: attitude error {}", worst.1);
        assert!(
            s.position[1].abs() < 0.01,
            "{kind:?}: did not return, y = {}",
            s.position[1]
        );
    }
}

#[test]
fn trotting_in_place_stays_upright() {
    for kind in [RobotKind::A1, RobotKind::Aliengo, RobotKind::Go1] {
        let (track, end, _) = run(kind, GaitKind::Trot, 6.0, 1.0, 0.0, |_| {
            TrunkCommand::default()
        });
        eprintln!(
            "{kind:?} trot in place: height err {:.3} m, tilt {:.3} rad, drift {:.3} m",
            track.max_height_err,
            track.max_tilt,
            end.position[0].hypot(end.position[1])
        );
        assert_eq!(track.failures, 0);
        // The diagonal support sags a little each half cycle.
        assert!(
            track.max_height_err < 0.03,
            "{kind:?}: height {}",
            track.max_height_err
        );
        assert!(track.max_tilt < 0.05);
        assert!(end.position[0].hypot(end.position[1]) < 0.05);
    }
}

#[test]
fn walking_tracks_the_commanded_speed() {
    for (kind, gait) in [
        (RobotKind::A1, GaitKind::Trot),
        (RobotKind::Aliengo, GaitKind::Trot),
        (RobotKind::Go1, GaitKind::Trot),
        (RobotKind::A1, GaitKind::Walk),
        (RobotKind::Aliengo, GaitKind::Walk),
        (RobotKind::Go1, GaitKind::Walk),
    ] {
        let v = 0.3;
        let (track, _, samples) = run(kind, gait, 8.0, 2.0, 0.0, |t| TrunkCommand {
            position: [v * t, 0.0],
            velocity: [v, 0.0],
            ..TrunkCommand::default()
        });
        // Mean speed over the last 5 s.
        let a = samples.iter().find(|s| s.0 >= 3.0 - 1e-9).unwrap();
        let b = samples.last().unwrap();
        let speed = (b.1.position[0] - a.1.position[0]) / (b.0 - a.0);
        let lag = b.0 * v - b.1.position[0];
        eprintln!(
            "{kind:?} {gait:?} at {v} m/s: speed {speed:.3} m/s, lag {lag:.3} m, height err {:.3}, tilt {:.3}, lateral {:.3}",
            track.max_height_err, track.max_tilt, b.1.position[1]
        );
        assert_eq!(track.failures, 0);
        assert!((speed - v).abs() < 0.02, "{kind:?} {gait:?}: speed {speed}");
        // Measured within 5 cm of the moving reference.
        assert!(lag.abs() < 0.1, "{kind:?} {gait:?}: position lag {lag}");
        assert!(b.1.position[1].abs() < 0.05);
        assert!(track.max_tilt < 0.08);
    }
}

/// A trotting robot under a constant push at its front (the object's reaction, 80 % of what
/// the trot can hold) leans into it and stays upright; it yields some ground (the trot's
/// diagonal support cannot balance the push's pitch moment without rolling, docs/controller.md).
#[test]
fn trotting_into_a_constant_push_stays_upright() {
    for kind in [RobotKind::A1, RobotKind::Aliengo, RobotKind::Go1] {
        let push = 0.8 * RobotModel::of(kind).trot_push_capacity(0.6, 9.81);
        let (track, end, _) = run(kind, GaitKind::Trot, 6.0, 1.0, push, |_| TrunkCommand {
            push_force: [push, 0.0],
            ..TrunkCommand::default()
        });
        eprintln!(
            "{kind:?} trot, push {push:.1} N: height err {:.3} m, tilt {:.3} rad, x {:.3} m",
            track.max_height_err, track.max_tilt, end.position[0]
        );
        assert_eq!(track.failures, 0);
        // Upright: roll and pitch within 0.2 rad (measured 0.06-0.11), height within 5 cm.
        assert!(track.max_tilt < 0.2, "{kind:?}: tilt {}", track.max_tilt);
        assert!(track.max_height_err < 0.05);
    }
}

/// Pushing a still wall through the compliant pad with the walking gait (the pushing gait of
/// the `full` simulation): the measured contact force tracks the commanded push.
#[test]
fn pushing_a_wall_delivers_the_commanded_force() {
    for kind in [RobotKind::A1, RobotKind::Aliengo, RobotKind::Go1] {
        let robot = RobotModel::of(kind);
        let settings = ControllerSettings::for_robot(kind).with_gait(GaitKind::Walk);
        let mut q = Quadruped::new(robot, settings, [0.0, 0.0, 0.0], 0.8, DT, None);
        let face = WorldFace {
            centre: [q.front()[0], 0.0],
            normal: [1.0, 0.0],
            tangent: [0.0, 1.0],
            half_extent: 0.25,
        };
        let push = 25.0;
        let cmd = TrunkCommand {
            push_force: [push, 0.0],
            push_normal: Some([1.0, 0.0]),
            ..TrunkCommand::default()
        };
        let mut sum = 0.0;
        let mut n = 0;
        let mut max_tilt: f64 = 0.0;
        for i in 0..6000 {
            let t = i as f64 * DT;
            let s = q.state();
            let front = q.front();
            let c = face_contact(
                &FaceContactSettings::default(),
                &face,
                front,
                [s.velocity[0], s.velocity[1]],
                [0.0; 2],
            )
            .map_or(0.0, |c| c.force_n);
            let ext = [PointForce {
                point: [front[0], front[1], s.position[2]],
                force: [-c, 0.0, 0.0],
            }];
            assert!(!matches!(q.step(t, DT, &s, &cmd, &ext), Some(Err(_))));
            if t >= 2.0 {
                sum += c;
                n += 1;
                max_tilt = max_tilt.max(s.rpy[0].abs()).max(s.rpy[1].abs());
            }
            assert!(!q.fallen());
        }
        let mean = sum / n as f64;
        eprintln!("{kind:?} walk against a wall: commanded {push} N, measured mean {mean:.2} N, tilt {max_tilt:.3}");
        assert!(
            (mean - push).abs() < 0.1 * push,
            "{kind:?}: measured {mean} N for {push} N"
        );
        assert!(max_tilt < 0.1);
    }
}

/// Every solved QP is feasible, and no worse than a feasible reference point (the static
/// weight split with each stance foot leaning the push's share).
#[test]
fn qp_solutions_are_feasible_and_no_worse_than_a_reference_point() {
    let (settings, problem) = q1_problem();
    let solvers: Vec<Box<dyn ForceSolver>> = vec![
        Box::new(ClarabelCondensed::new(settings.horizon)),
        Box::new(ClarabelSparse::new(settings.horizon)),
    ];
    let mut reference = vec![[[0.0; 3]; FEET]; settings.horizon];
    for (k, c) in problem.contact.iter().enumerate() {
        let n = c.iter().filter(|s| **s).count() as f64;
        for f in 0..FEET {
            if c[f] {
                reference[k][f] = [30.0 / n, 0.0, 20.0 * 9.81 / n];
            }
        }
    }
    assert_eq!(problem.constraint_violation(&settings, &reference), 0.0);
    let j_ref = problem.objective(&settings, &reference);
    for mut solver in solvers {
        let mut forces = vec![[[0.0; 3]; FEET]; settings.horizon];
        let info = solver.solve(&settings, &problem, &mut forces).unwrap();
        let viol = problem.constraint_violation(&settings, &forces);
        let j = problem.objective(&settings, &forces);
        // Active friction rows: the benchmark is meant to have some.
        let active = forces
            .iter()
            .flatten()
            .filter(|f| f[2] > 0.0 && (f[0].abs() - 0.2 * f[2]).abs() < 1e-4 * f[2])
            .count();
        eprintln!("{}: J = {j:.6} (reference {j_ref:.6}), violation {viol:.1e}, {active} feet on the pyramid's x faces", solver.name());
        assert!(viol < 1e-7, "{}: violation {viol}", solver.name());
        assert!(
            j <= j_ref,
            "{}: J {j} worse than the reference {j_ref}",
            solver.name()
        );
        assert!((info.objective - j).abs() < 1e-6 * j);
        assert!(active > 0, "friction rows should be active at Q1's optimum");
    }
}
