//! An LQ problem is solved in one SQP iteration, and the solution equals the dense KKT
//! solution computed independently with faer.

mod common;
use common::*;
use faer::linalg::solvers::Solve;
use nalgebra::DMatrix;
use ocp_core::*;
use ocp_sqp::*;

/// Exact RK4 step matrices of `xdot = Ac x + Bc u` (the truncated exponential series).
fn rk4_matrices(ac: &DMatrix<f64>, bc: &DMatrix<f64>, h: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = ac.nrows();
    let i = DMatrix::<f64>::identity(n, n);
    let a2 = ac * ac;
    let a3 = &a2 * ac;
    let a4 = &a3 * ac;
    let ad = &i + ac * h + &a2 * (h * h / 2.0) + &a3 * (h.powi(3) / 6.0) + &a4 * (h.powi(4) / 24.0);
    let bd =
        (&i * h + ac * (h * h / 2.0) + &a2 * (h.powi(3) / 6.0) + &a3 * (h.powi(4) / 24.0)) * bc;
    (ad, bd)
}

#[test]
fn lq_problem_matches_dense_kkt_solution() {
    for (seed, nx, nu, n) in [(1u64, 4, 2, 10), (2, 6, 3, 25), (3, 3, 1, 40)] {
        let mut rng = seeded(seed);
        let ac = random_matrix(&mut rng, nx, nx, 0.8);
        let bc = random_matrix(&mut rng, nx, nu, 1.0);
        let q = random_spd(&mut rng, nx, 0.1);
        let r = random_spd(&mut rng, nu, 0.1);
        let qf = random_spd(&mut rng, nx, 1.0);
        let dt = 0.1;
        // A time-varying reference with samples off the grid (exercises interpolation).
        let times: Vec<f64> = (0..7).map(|i| 0.37 * i as f64).collect();
        let states: Vec<f64> = (0..7 * nx)
            .map(|_| rand::Rng::random_range(&mut rng, -1.0..1.0))
            .collect();
        let inputs: Vec<f64> = (0..7 * nu)
            .map(|_| rand::Rng::random_range(&mut rng, -1.0..1.0))
            .collect();
        let reference = ReferenceTrajectory::new(nx, nu, times, states, inputs).unwrap();
        let x0: Vec<f64> = (0..nx)
            .map(|_| rand::Rng::random_range(&mut rng, -2.0..2.0))
            .collect();

        let mut problem = OcpProblem::new(AutoDiff(LinearDynamics {
            a: ac.clone(),
            b: bc.clone(),
        }));
        problem
            .add_stage_cost(
                "track",
                QuadraticTrackingCost::new(q.clone(), r.clone()).unwrap(),
            )
            .unwrap();
        problem
            .add_terminal_cost(
                "final",
                QuadraticTrackingCost::terminal(qf.clone()).unwrap(),
            )
            .unwrap();
        problem.reference = reference.clone();
        let settings = SqpSettings::default().with_horizon(n, dt);
        let mut solver = SqpSolver::new(problem, settings).unwrap();
        let report = solver.solve(0.0, &x0).unwrap().clone();
        assert_eq!(report.status, SqpStatus::Converged, "{report:?}");
        assert_eq!(report.iterations, 1, "an LQ problem takes one step");
        assert_eq!(report.trial_points, 1, "its full step is accepted");

        // Dense KKT: z = [x_1..x_N, u_0..u_{N-1}], constraints x_{k+1} - A x_k - B u_k = 0.
        let (ad, bd) = rk4_matrices(&ac, &bc, dt);
        let nz = n * nx + n * nu;
        let nc = n * nx;
        let xi = |k: usize| (k - 1) * nx; // k >= 1
        let ui = |k: usize| n * nx + k * nu;
        let mut kkt = faer::Mat::<f64>::zeros(nz + nc, nz + nc);
        let mut rhs = faer::Mat::<f64>::zeros(nz + nc, 1);
        let mut xr = vec![0.0; nx];
        let mut ur = vec![0.0; nu];
        for k in 0..n {
            reference.interpolate(k as f64 * dt, &mut xr, &mut ur);
            if k >= 1 {
                for a in 0..nx {
                    for b in 0..nx {
                        kkt[(xi(k) + a, xi(k) + b)] += dt * q[(a, b)];
                        rhs[(xi(k) + a, 0)] += dt * q[(a, b)] * xr[b];
                    }
                }
            }
            for a in 0..nu {
                for b in 0..nu {
                    kkt[(ui(k) + a, ui(k) + b)] += dt * r[(a, b)];
                    rhs[(ui(k) + a, 0)] += dt * r[(a, b)] * ur[b];
                }
            }
        }
        reference.interpolate(n as f64 * dt, &mut xr, &mut []);
        for a in 0..nx {
            for b in 0..nx {
                kkt[(xi(n) + a, xi(n) + b)] += qf[(a, b)];
                rhs[(xi(n) + a, 0)] += qf[(a, b)] * xr[b];
            }
        }
        for k in 0..n {
            let row = nz + k * nx;
            for a in 0..nx {
                // + x_{k+1}
                kkt[(row + a, xi(k + 1) + a)] = 1.0;
                kkt[(xi(k + 1) + a, row + a)] = 1.0;
                for b in 0..nx {
                    if k >= 1 {
                        kkt[(row + a, xi(k) + b)] = -ad[(a, b)];
                        kkt[(xi(k) + b, row + a)] = -ad[(a, b)];
                    } else {
                        rhs[(row + a, 0)] += ad[(a, b)] * x0[b];
                    }
                }
                for b in 0..nu {
                    kkt[(row + a, ui(k) + b)] = -bd[(a, b)];
                    kkt[(ui(k) + b, row + a)] = -bd[(a, b)];
                }
            }
        }
        let sol = kkt.partial_piv_lu().solve(&rhs);
        let mut worst: f64 = 0.0;
        for k in 1..=n {
            for a in 0..nx {
                worst = worst.max((solver.states()[k][a] - sol[(xi(k) + a, 0)]).abs());
            }
        }
        for k in 0..n {
            for a in 0..nu {
                worst = worst.max((solver.inputs()[k][a] - sol[(ui(k) + a, 0)]).abs());
            }
        }
        assert!(
            worst < 1e-9,
            "seed {seed}: max deviation from the dense KKT solution {worst:e}"
        );
        // The costates are the KKT multipliers of the dynamics (up to the sign convention).
        for k in 0..n {
            for a in 0..nx {
                let nu_dense = sol[(nz + k * nx + a, 0)];
                let lam = solver.costates()[k + 1][a];
                assert!(
                    (lam + nu_dense).abs() < 1e-7 * (1.0 + lam.abs()),
                    "costate {k},{a}: {lam} vs {nu_dense}"
                );
            }
        }
    }
}
