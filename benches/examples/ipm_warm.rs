//! Warm start of the interior-point LQ solver, measured on the benchmark problem
//! (`docs/ipm.md`): iterations of a warm-started solve from the solution of the unperturbed
//! problem against a cold solve, for several slack/multiplier margins and perturbations of
//! the linear cost terms and the initial state.
//!
//! `cargo run --release -p stack-benches --example ipm_warm`
use ocp_sqp::ipm::{IpmSettings, IpmSolver};

fn main() {
    for n in [10usize, 50, 200] {
        let (mut p, x0) = stack_benches::constrained_lq::problem(n);
        for margin in [1e-1, 1e-2, 1e-3, 1e-4, 1e-6] {
            let mut line = format!("N {n} margin {margin:e}:");
            for pert in [0.0, 0.02, 0.1] {
                let mut s = IpmSolver::new(&p, IpmSettings::default()).unwrap();
                s.solve(&p, &x0).unwrap();
                for st in &mut p.stages {
                    st.lq.q *= 1.0 + pert;
                }
                let x0p: Vec<f64> = x0.iter().map(|v| v * (1.0 + pert)).collect();
                s.settings_mut().warm_start = true;
                s.settings_mut().warm_start_margin = margin;
                let w = s.solve(&p, &x0p).unwrap().clone();
                let mut c = IpmSolver::new(&p, IpmSettings::default()).unwrap();
                let cr = c.solve(&p, &x0p).unwrap().clone();
                for st in &mut p.stages {
                    st.lq.q /= 1.0 + pert;
                }
                line += &format!(
                    "  +{pert}: warm {:?} {} / cold {:?} {} (|dobj| {:.0e})",
                    w.status,
                    w.iterations,
                    cr.status,
                    cr.iterations,
                    (w.objective - cr.objective).abs()
                );
            }
            println!("{line}");
        }
    }
}
