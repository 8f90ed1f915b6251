//! The planar quadrotor of `quadrotor_hard_bounds` flown by MPC from rest at the origin to a
//! hover at (4, 2) m past the obstacle, twice: with plain relaxed barriers on the obstacle and
//! on the thrust bounds, and with the same barriers saturated (`Saturated`).
//!
//! What it shows a user: a relaxed barrier keeps pushing however far the constraint is (its
//! slope is `-rho / h` for every `h` above `eps`). In closed loop the quadrotor then hovers where
//! that push balances the tracking cost, not at the set-point: the obstacle's barrier, whose
//! row is still 1.7 m from its boundary at the goal, holds the quadrotor 0.24 m off the goal,
//! on the side away from the obstacle. Saturating the barrier (`c tanh(h / c)` inside the
//! penalty, on the satisfied side only) leaves it as it is near the boundary and removes its
//! far field, and with it the offset. Measured (docs/framework.md): 0.235 m against 4e-5 m,
//! the least clearance 0.027 m against 0.030 m.
//!
//! Run: `cargo run --release -p ocp-sqp --example quadrotor_mpc`.

#[path = "quadrotor_hard_bounds.rs"]
#[allow(dead_code)]
mod quadrotor;

use ocp_core::*;
use ocp_sqp::*;
use quadrotor::{Clearance, PlanarQuadrotor, HOVER, OBSTACLE, T_MAX};

/// The hover the MPC is asked to hold.
pub const GOAL: [f64; 6] = [4.0, 2.0, 0.0, 0.0, 0.0, 0.0];

/// The MPC's problem: tracking the hover at [`GOAL`], the obstacle's clearance and the thrust
/// bounds as relaxed barriers, saturated at `saturation` (m for the clearance, N for the
/// thrusts) when it is given.
pub fn problem(saturation: Option<f64>) -> Result<OcpProblem, OcpError> {
    let mut p = OcpProblem::new(AutoDiff(PlanarQuadrotor));
    p.reference = ReferenceTrajectory::constant(&GOAL, &[HOVER, HOVER])?;
    p.add_stage_cost(
        "tracking",
        QuadraticTrackingCost::diagonal(&[0.1; 6], &[0.01, 0.01])?,
    )?;
    p.add_terminal_cost(
        "goal",
        QuadraticTrackingCost::diagonal(&[100.0, 100.0, 10.0, 10.0, 10.0, 10.0], &[])?,
    )?;
    let thrust = BoxConstraint::new(
        6,
        2,
        &[
            (BoundTarget::Input(0), 0.0, T_MAX),
            (BoundTarget::Input(1), 0.0, T_MAX),
        ],
    )?;
    let barrier = RelaxedBarrier::new(0.05, 0.02)?;
    match saturation {
        None => {
            p.add_soft_constraint("obstacle", AutoDiff(Clearance), barrier)?;
            p.add_soft_constraint("thrust", thrust, barrier)?;
        }
        Some(c) => {
            let saturated = Saturated::new(barrier, c)?;
            p.add_soft_constraint("obstacle", AutoDiff(Clearance), saturated)?;
            p.add_soft_constraint("thrust", thrust, saturated)?;
        }
    }
    Ok(p)
}

/// What one closed-loop flight did.
#[derive(Debug, Clone)]
pub struct Flight {
    /// Distance from the goal position at the end (m).
    pub final_error: f64,
    /// Height error at the end (m; negative below the goal).
    pub final_height_error: f64,
    /// Least clearance to the obstacle over the flight, its 5 cm margin included (m).
    pub least_clearance: f64,
    /// The MPC ticks' solve times after the first, in ms.
    pub tick_ms: Vec<f64>,
    /// Ticks that kept the previous plan.
    pub failed_ticks: usize,
}

/// Flies `seconds` of closed loop: a 20 Hz MPC (one SQP iteration a tick after a converged
/// first one, a 4 s horizon of 40 nodes) and a plant integrated at 1 kHz under the plan's
/// feedback policy.
pub fn fly(saturation: Option<f64>, seconds: f64) -> Result<Flight, Box<dyn std::error::Error>> {
    let settings = SqpSettings::default()
        .with_horizon(40, 0.1)
        .with_max_iterations(100);
    let mut solver = SqpSolver::new(problem(saturation)?, settings)?;
    for k in 0..40 {
        solver.set_input_guess(k, &[HOVER, HOVER])?;
    }
    let mut mpc = Mpc::new(solver, MpcSettings::default());
    let (tick_dt, plant_dt): (f64, f64) = (0.05, 0.001);
    let plant = AutoDiff(PlanarQuadrotor);
    let mut buf = DiscretizationBuffers::new(6, 2);
    let (mut x, mut next, mut u) = (vec![0.0; 6], [0.0; 6], [0.0; 2]);
    let mut flight = Flight {
        final_error: f64::NAN,
        final_height_error: f64::NAN,
        least_clearance: f64::INFINITY,
        tick_ms: Vec::new(),
        failed_ticks: 0,
    };
    let mut t = 0.0;
    let ticks = (seconds / tick_dt).round() as usize;
    for tick_index in 0..ticks {
        let tick = mpc.tick(t, &x)?;
        flight.failed_ticks += usize::from(tick.kept_previous_plan);
        if tick_index > 0 {
            flight.tick_ms.push(tick.solve_time.as_secs_f64() * 1e3);
        }
        for _ in 0..(tick_dt / plant_dt).round() as usize {
            mpc.plan().policy(t, &x, &mut u)?;
            let ctx = StageContext::at_time(t);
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
            t += plant_dt;
            let clearance = (x[0] - OBSTACLE[0]).hypot(x[1] - OBSTACLE[1]) - OBSTACLE[2] - 0.05;
            flight.least_clearance = flight.least_clearance.min(clearance);
        }
    }
    flight.final_error = (x[0] - GOAL[0]).hypot(x[1] - GOAL[1]);
    flight.final_height_error = x[1] - GOAL[1];
    Ok(flight)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("planar quadrotor, 12 s of 20 Hz MPC to a hover at (4, 2) m past the obstacle");
    for (label, saturation) in [("plain barriers", None), ("saturated, c = 0.3", Some(0.3))] {
        let mut flight = fly(saturation, 12.0)?;
        flight.tick_ms.sort_by(f64::total_cmp);
        let pick =
            |q: f64| flight.tick_ms[((flight.tick_ms.len() - 1) as f64 * q).round() as usize];
        println!(
            "{label:>20}: {:.2e} m from the goal at the end ({:+.2e} m in height), least clearance {:.3} m, tick median {:.3} ms, p99 {:.3} ms, {} failed ticks",
            flight.final_error,
            flight.final_height_error,
            flight.least_clearance,
            pick(0.5),
            pick(0.99),
            flight.failed_ticks,
        );
    }
    Ok(())
}
