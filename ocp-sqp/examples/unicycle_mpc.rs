//! The framework as a real-time MPC on a problem of its own: a unicycle drives to a goal past
//! a static obstacle and one that crosses its way, replanned at 20 Hz with one SQP iteration
//! a tick (`ocp_sqp::Mpc`: the previous plan shifted as the warm start).
//!
//! What it shows a user: per-tick parameters (the obstacles' observed positions and velocities
//! and a drift estimate, set in `OcpProblem::parameters` each tick without rebuilding anything),
//! a constraint that predicts the moving obstacle over the horizon from the stage time, the
//! plan's feedback policy applied between ticks, and a plant that differs from the model (a tail wind pushes it at 5 cm/s). The model
//! carries an additive drift velocity, estimated each tick from what the last plan predicted
//! and where the unicycle is (a disturbance observer): without it the wind would carry the
//! unicycle past the goal. It ends about 3 cm past the goal all the same: holding against the
//! wind takes a steady -0.05 m/s, and the relaxed barrier of the speed's lower bound (-0.2 m/s)
//! pulls that input toward the middle of its range.
//!
//! With `--two-phase`, every tick after the first runs in two phases (`Mpc::prepare` right
//! after the previous tick, with the parameters known then; `Mpc::feedback` when the state is
//! measured): the time from the measurement to the plan is then one forward Riccati pass. The
//! drift estimate, which needs the measurement, enters one tick later than in the one-call
//! loop.
//!
//! Run: `cargo run --release -p ocp-sqp --example unicycle_mpc [-- --two-phase]` (prints the
//! outcome and the tick times; writes `unicycle_mpc.svg`, or `unicycle_mpc_two_phase.svg`).

#[path = "support/svg.rs"]
mod svg;

use ocp_core::*;
use ocp_sqp::*;

/// `x = [px, py, heading]`, `u = [speed, turn rate]`.
struct Unicycle;

impl DynamicsFn for Unicycle {
    fn nx(&self) -> usize {
        3
    }
    fn nu(&self) -> usize {
        2
    }
    fn n_params(&self) -> usize {
        DRIFT + 2
    }
    fn flow<D: Scalar>(&self, ctx: &StageContext, x: &[D], u: &[D], xdot: &mut [D]) {
        let drift = &ctx.params[DRIFT..DRIFT + 2];
        xdot[0] = u[0] * x[2].cos() + drift[0];
        xdot[1] = u[0] * x[2].sin() + drift[1];
        xdot[2] = u[1];
    }
}

/// The parameters: `[t0, drift_x, drift_y]`, then per obstacle `[x, y, vx, vy, radius]` as
/// observed at `t0`.
const DRIFT: usize = 1;
const OBSTACLES_AT: usize = 3;
const PER_OBSTACLE: usize = 5;

/// Room kept beyond each obstacle's radius (m): the barrier is a penalty, and the plant is not
/// the model.
const MARGIN_M: f64 = 0.1;

/// Clearance `|p - o_j(t)| - r_j - margin` to every obstacle, `o_j(t)` predicted at constant velocity
/// from the tick's observation.
struct Clearance {
    obstacles: usize,
}

impl ConstraintFn for Clearance {
    fn nx(&self) -> usize {
        3
    }
    fn nu(&self) -> usize {
        2
    }
    fn nh(&self) -> usize {
        self.obstacles
    }
    // Declared, so that a problem whose parameters were not set is refused with this term's
    // name instead of indexing past them.
    fn n_params(&self) -> usize {
        OBSTACLES_AT + PER_OBSTACLE * self.obstacles
    }
    fn constraint<D: Scalar>(&self, ctx: &StageContext, x: &[D], _u: &[D], h: &mut [D]) {
        let tau = ctx.t - ctx.params[0];
        for (j, hj) in h.iter_mut().enumerate() {
            let o =
                &ctx.params[OBSTACLES_AT + PER_OBSTACLE * j..OBSTACLES_AT + PER_OBSTACLE * (j + 1)];
            let dx = x[0] - (o[0] + o[2] * tau);
            let dy = x[1] - (o[1] + o[3] * tau);
            *hj = (dx * dx + dy * dy).sqrt() - o[4] - MARGIN_M;
        }
    }
}

/// The true obstacles: a static one, and one crossing the straight line at 0.25 m/s.
fn obstacles_at(t: f64) -> [[f64; 5]; 2] {
    [
        [2.0, 0.15, 0.0, 0.0, 0.4],
        [3.6, -1.8 + 0.25 * t, 0.0, 0.25, 0.35],
    ]
}

/// Hands the problem this tick's parameters: the drift estimate and the obstacles as observed at
/// `t`.
fn set_parameters(mpc: &mut Mpc, t: f64, drift: &[f64; 2]) {
    let params = &mut mpc.solver_mut().problem_mut().parameters;
    params[0] = t;
    params[DRIFT..DRIFT + 2].copy_from_slice(drift);
    for (j, o) in obstacles_at(t).iter().enumerate() {
        params[OBSTACLES_AT + PER_OBSTACLE * j..OBSTACLES_AT + PER_OBSTACLE * (j + 1)]
            .copy_from_slice(o);
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let two_phase = match std::env::args().nth(1).as_deref() {
        None => false,
        Some("--two-phase") => true,
        Some(other) => {
            eprintln!("unicycle_mpc: unknown argument {other:?} (the only option is --two-phase)");
            std::process::exit(2);
        }
    };
    let goal = [6.0, 0.0, 0.0];
    let mut problem = OcpProblem::new(AutoDiff(Unicycle));
    problem.parameters = vec![0.0; OBSTACLES_AT + PER_OBSTACLE * 2];
    problem.reference = ReferenceTrajectory::constant(&goal, &[0.0, 0.0])?;
    problem.add_stage_cost(
        "effort",
        QuadraticTrackingCost::diagonal(&[0.5, 0.5, 0.0], &[0.1, 0.05])?,
    )?;
    problem.add_terminal_cost(
        "goal",
        QuadraticTrackingCost::terminal(nalgebra::DMatrix::from_diagonal(
            &nalgebra::DVector::from_row_slice(&[50.0, 50.0, 5.0]),
        ))?,
    )?;
    problem.add_soft_constraint(
        "clearance",
        AutoDiff(Clearance { obstacles: 2 }),
        RelaxedBarrier::new(0.05, 0.02)?,
    )?;
    problem.add_soft_constraint(
        "input_bounds",
        BoxConstraint::new(
            3,
            2,
            &[
                (BoundTarget::Input(0), -0.2, 1.0),
                (BoundTarget::Input(1), -1.5, 1.5),
            ],
        )?,
        RelaxedBarrier::new(0.05, 0.02)?,
    )?;
    // A 4 s horizon of 40 nodes; the first tick solves to convergence, then one iteration each.
    let settings = SqpSettings::default()
        .with_horizon(40, 0.1)
        .with_max_iterations(100);
    let solver = SqpSolver::new(problem, settings)?;
    let mut mpc = Mpc::new(
        solver,
        MpcSettings {
            iterations_per_tick: 1,
            first_tick_iterations: 100,
            ..Default::default()
        },
    );

    let (tick_dt, plant_dt): (f64, f64) = (0.05, 0.001);
    let plant = AutoDiff(Unicycle); // integrated with zero drift: the wind is added on top
    let plant_params = vec![0.0; OBSTACLES_AT];
    let mut drift = [0.0; 2];
    let mut predicted: Option<[f64; 2]> = None;
    let mut buf = DiscretizationBuffers::new(3, 2);
    let mut x = vec![0.0, 0.0, 0.0];
    let (mut u, mut next) = ([0.0; 2], [0.0; 3]);
    let mut path = vec![(x[0], x[1])];
    let mut tick_ms = Vec::new();
    let mut preparation_ms = Vec::new();
    let (mut min_clearance, mut failures) = (f64::INFINITY, 0);
    // When the unicycle came closest to the moving obstacle, and where both were then.
    let mut closest = (f64::INFINITY, 0.0, [0.0; 2]);
    let mut t = 0.0;
    let mut arrived = None;
    while t < 20.0 {
        // The drift estimate: half of what the last plan's position prediction missed by,
        // as a velocity, added each tick.
        if let Some(p) = predicted {
            for a in 0..2 {
                drift[a] += 0.5 * (x[a] - p[a]) / tick_dt;
            }
        }
        let tick = if two_phase && mpc.has_plan() {
            // Prepared at the end of the last tick: only the forward pass is left.
            mpc.feedback(&x)?
        } else {
            // Observe the obstacles and hand them, with the drift, to the problem as this
            // tick's parameters.
            set_parameters(&mut mpc, t, &drift);
            mpc.tick(t, &x)?
        };
        if tick.kept_previous_plan {
            failures += 1;
        }
        tick_ms.push(tick.solve_time.as_secs_f64() * 1e3);
        let mut at_next = [0.0; 3];
        mpc.plan().state_at(t + tick_dt, &mut at_next)?;
        predicted = Some([at_next[0], at_next[1]]);
        if two_phase {
            // The next tick's preparation, while the plant runs: with the obstacles as observed
            // now (the constraint predicts them forward) and the drift as estimated now.
            set_parameters(&mut mpc, t, &drift);
            let prepared = mpc.prepare(t + tick_dt)?;
            preparation_ms.push(prepared.time.as_secs_f64() * 1e3);
        }
        // The plant until the next tick: the plan's feedback policy, and a tail wind the
        // model does not know.
        for _ in 0..(tick_dt / plant_dt).round() as usize {
            mpc.plan().policy(t, &x, &mut u)?;
            let ctx = StageContext {
                params: &plant_params,
                ..StageContext::at_time(t)
            };
            discrete_step(
                &plant,
                Integrator::Rk4,
                &ctx,
                plant_dt,
                &x,
                &u,
                &mut next,
                &mut buf,
            );
            x.copy_from_slice(&next);
            x[0] += 0.05 * plant_dt;
            t += plant_dt;
            for (j, o) in obstacles_at(t).iter().enumerate() {
                let c = (x[0] - o[0]).hypot(x[1] - o[1]) - o[4];
                min_clearance = min_clearance.min(c);
                if j == 1 && c < closest.0 {
                    closest = (c, t, [x[0], x[1]]);
                }
            }
        }
        path.push((x[0], x[1]));
        let dist = (x[0] - goal[0]).hypot(x[1] - goal[1]);
        if arrived.is_none() && dist < 0.05 {
            arrived = Some(t);
        }
    }

    let first = tick_ms[0];
    let mut rest = tick_ms[1..].to_vec();
    rest.sort_by(f64::total_cmp);
    let pick = |q: f64| rest[((rest.len() - 1) as f64 * q).round() as usize];
    println!(
        "arrived within 5 cm of the goal: {}; final position ({:.3}, {:.3}); least true clearance {:.3} m; {} ticks, {} failed",
        arrived.map_or("no".to_string(), |t| format!("at {t:.2} s")),
        x[0],
        x[1],
        min_clearance,
        tick_ms.len(),
        failures
    );
    println!(
        "drift estimated at the end: ({:.3}, {:.3}) m/s",
        drift[0], drift[1]
    );
    if two_phase {
        preparation_ms.sort_by(f64::total_cmp);
        let prep =
            |q: f64| preparation_ms[((preparation_ms.len() - 1) as f64 * q).round() as usize];
        println!(
            "first solve {first:.2} ms; two-phase ticks: feedback (measurement to plan) median {:.4} ms, p99 {:.4} ms, max {:.4} ms; preparation median {:.3} ms, p99 {:.3} ms",
            pick(0.5),
            pick(0.99),
            rest[rest.len() - 1],
            prep(0.5),
            prep(0.99)
        );
    } else {
        println!(
            "first solve {first:.2} ms; real-time ticks median {:.3} ms, p99 {:.3} ms, max {:.3} ms (one SQP iteration each)",
            pick(0.5),
            pick(0.99),
            rest[rest.len() - 1]
        );
    }
    let track: Vec<(f64, f64)> = (0..=80)
        .map(|i| {
            let o = obstacles_at(0.25 * i as f64)[1];
            (o[0], o[1])
        })
        .collect();
    // The obstacles where they were when the unicycle passed closest to the moving one, and
    // the unicycle then (the small circle).
    let (clear, t_close, p_close) = closest;
    let mut circles: Vec<svg::Circle> = obstacles_at(t_close)
        .iter()
        .map(|o| svg::Circle {
            center: (o[0], o[1]),
            radius: o[4],
        })
        .collect();
    circles.push(svg::Circle {
        center: (p_close[0], p_close[1]),
        radius: 0.05,
    });
    println!(
        "closest to the moving obstacle at {t_close:.2} s: {clear:.3} m from its edge, at ({:.2}, {:.2})",
        p_close[0], p_close[1]
    );
    let series = [
        svg::Series {
            points: path,
            color: "#1f77b4",
            label: "unicycle, closed loop",
        },
        svg::Series {
            points: track,
            color: "#999999",
            label: "moving obstacle's track",
        },
    ];
    let figure = if two_phase {
        "unicycle_mpc_two_phase.svg"
    } else {
        "unicycle_mpc.svg"
    };
    svg::save(
        figure,
        svg::plot(
            "Unicycle MPC past a crossing obstacle (x, y in m)",
            &series,
            &circles,
            true,
        ),
    );
    Ok(())
}
