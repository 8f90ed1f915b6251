//! Identities of the object model (SPEC 3.2-3.5).

use approx::assert_relative_eq;
use loco_manip_app::object::*;
use loco_manip_app::robots::{ContactSite, Face};
use num_dual::Dual64;
use rand::{rngs::StdRng, Rng, SeedableRng};

fn random_params(rng: &mut StdRng) -> InertialParams {
    InertialParams::from_physical(
        rng.random_range(1.0..20.0),
        rng.random_range(0.1..2.0),
        [rng.random_range(-0.2..0.2), rng.random_range(-0.2..0.2)],
    )
}

fn v3(rng: &mut StdRng) -> [f64; 3] {
    [
        rng.random_range(-2.0..2.0),
        rng.random_range(-2.0..2.0),
        rng.random_range(-2.0..2.0),
    ]
}

fn coriolis_matrix(psi: &InertialParams, theta: f64, omega: f64) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for j in 0..3 {
        let mut e = [0.0; 3];
        e[j] = 1.0;
        let col = coriolis_times(psi, &Rotation::new(theta), omega, e);
        for i in 0..3 {
            c[i][j] = col[i];
        }
    }
    c
}

#[test]
#[allow(clippy::needless_range_loop)]
fn hdot_minus_two_c_is_skew_symmetric() {
    let mut rng = StdRng::seed_from_u64(1);
    for _ in 0..50 {
        let psi = random_params(&mut rng);
        let theta = rng.random_range(-3.0..3.0);
        let omega = rng.random_range(-2.0..2.0);
        // Hdot = dH/dtheta * omega, by a dual number in theta.
        let h = mass_matrix(&psi, &Rotation::new(Dual64::from(theta).derivative()));
        let c = coriolis_matrix(&psi, theta, omega);
        let mut n = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                n[i][j] = h[i][j].eps * omega - 2.0 * c[i][j];
            }
        }
        for i in 0..3 {
            for j in 0..3 {
                assert!(
                    (n[i][j] + n[j][i]).abs() < 1e-12,
                    "N + N^T = {} at ({i},{j})",
                    n[i][j] + n[j][i]
                );
            }
        }
        // And not trivially: C is not zero for a COM off p.
        assert!(c[0][2].abs() + c[1][2].abs() > 0.0 || omega == 0.0);
    }
}

#[test]
fn inertial_regressor_reproduces_h_and_c() {
    let mut rng = StdRng::seed_from_u64(2);
    for _ in 0..100 {
        let psi = random_params(&mut rng);
        let theta = rng.random_range(-3.0..3.0);
        let omega = rng.random_range(-2.0..2.0);
        let (vr, ar) = (v3(&mut rng), v3(&mut rng));
        let h = mass_matrix(&psi, &Rotation::new(theta));
        let cv = coriolis_times(&psi, &Rotation::new(theta), omega, vr);
        let y = inertial_regressor(&Rotation::new(theta), omega, vr, ar);
        for i in 0..3 {
            let direct: f64 = (0..3).map(|j| h[i][j] * ar[j]).sum::<f64>() + cv[i];
            let by_regressor: f64 = (0..4).map(|j| y[i][j] * psi.0[j]).sum();
            assert_relative_eq!(direct, by_regressor, epsilon = 1e-12, max_relative = 1e-12);
        }
    }
}

/// `solve_mass_matrix(H a) = a` to `eps`; returns `H a`.
fn assert_solve_inverts_h(psi: &InertialParams, theta: f64, a: [f64; 3], eps: f64) -> [f64; 3] {
    let h = mass_matrix(psi, &Rotation::new(theta));
    let rhs: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| h[i][j] * a[j]).sum());
    let back = solve_mass_matrix(psi, &Rotation::new(theta), rhs);
    for i in 0..3 {
        assert_relative_eq!(back[i], a[i], epsilon = eps);
    }
    rhs
}

#[test]
fn mass_matrix_solve_inverts_h() {
    let mut rng = StdRng::seed_from_u64(3);
    for _ in 0..50 {
        let psi = random_params(&mut rng);
        let theta = rng.random_range(-3.0..3.0);
        assert_solve_inverts_h(&psi, theta, v3(&mut rng), 1e-10);
    }
}

/// `mass_matrix_times` is `H v` with `H` from `mass_matrix`, off-centre and centred masses
/// alike (the CLF forms `Y_I Psi` through it).
#[test]
#[allow(clippy::needless_range_loop)]
fn mass_matrix_times_is_the_product_with_h() {
    let mut rng = StdRng::seed_from_u64(5);
    for trial in 0..40 {
        let psi = if trial % 2 == 0 {
            random_params(&mut rng)
        } else {
            InertialParams::from_physical(rng.random_range(1.0..20.0), 0.7, [0.0, 0.0])
        };
        let rot = Rotation::new(rng.random_range(-3.0..3.0));
        let v = v3(&mut rng);
        let h = mass_matrix(&psi, &rot);
        let hv = mass_matrix_times(&psi, &rot, v);
        for i in 0..3 {
            let want: f64 = (0..3).map(|j| h[i][j] * v[j]).sum();
            assert_relative_eq!(hv[i], want, epsilon = 1e-12);
        }
    }
}

/// With the centre of mass at `p` the solve and the Coriolis term take their diagonal fast
/// path; it must agree with `H` and `C` built entry by entry, derivatives included.
#[test]
fn centred_mass_fast_path_matches_h_and_c() {
    let mut rng = StdRng::seed_from_u64(4);
    for _ in 0..20 {
        let psi = InertialParams::from_physical(
            rng.random_range(1.0..20.0),
            rng.random_range(0.1..2.0),
            [0.0, 0.0],
        );
        let theta = rng.random_range(-3.0..3.0);
        let a = v3(&mut rng);
        let rhs = assert_solve_inverts_h(&psi, theta, a, 1e-12);
        let omega = rng.random_range(-2.0..2.0);
        let c = coriolis_matrix(&psi, theta, omega);
        assert!(c.iter().flatten().all(|&v| v == 0.0), "{c:?}");
        // Dual numbers: d(a_x)/d(rhs_x) = 1 / m through the fast path.
        let rhs_d = [
            Dual64::from(rhs[0]).derivative(),
            Dual64::from(rhs[1]),
            Dual64::from(rhs[2]),
        ];
        let back_d = solve_mass_matrix(&psi, &Rotation::new(Dual64::from(theta)), rhs_d);
        assert_relative_eq!(back_d[0].eps, 1.0 / psi.mass(), epsilon = 1e-12);
        assert_eq!(back_d[1].eps, 0.0);
    }
}

#[test]
fn wrench_of_known_pushes() {
    // Unit square footprint 0.5 m; push 10 N on -x at d = 0.1 (point (-0.25, 0.1)), 4 N on -y at d = 0.
    let site = |face: Face| ContactSite {
        normal: face.inward_normal(),
        tangent: face.tangent(),
        origin: face.centre(0.5, 0.5),
        standoff: 0.35,
    };
    let sites = [site(Face::MinusX), site(Face::MinusY)];
    let w = robot_wrench(&Rotation::new(0.0), &sites, &[10.0, 4.0], &[0.1, 0.0]);
    // Force (10, 4); moment r x F: (-0.25, 0.1) x (10, 0) = -1.0; (0, -0.25) x (0, 4) = 0.
    assert_relative_eq!(w[0], 10.0, epsilon = 1e-12);
    assert_relative_eq!(w[1], 4.0, epsilon = 1e-12);
    assert_relative_eq!(w[2], -1.0, epsilon = 1e-12);
    // Rotating the object by 90 degrees rotates the force, keeps the moment.
    let w = robot_wrench(
        &Rotation::new(std::f64::consts::FRAC_PI_2),
        &sites,
        &[10.0, 4.0],
        &[0.1, 0.0],
    );
    assert_relative_eq!(w[0], -4.0, epsilon = 1e-12);
    assert_relative_eq!(w[1], 10.0, epsilon = 1e-12);
    assert_relative_eq!(w[2], -1.0, epsilon = 1e-12);
}

#[test]
fn friction_regressor_is_a_smoothed_unit_direction() {
    let y = friction_regressor([3.0, 4.0, -2.0]);
    let n = (25.0f64 + FRICTION_SMOOTHING.powi(2)).sqrt();
    assert_relative_eq!(y[0], 3.0 / n, epsilon = 1e-14);
    assert_relative_eq!(y[1], 4.0 / n, epsilon = 1e-14);
    assert!(y[2] < -0.99 && y[2] > -1.0);
    let y0 = friction_regressor([0.0, 0.0, 0.0]);
    assert_eq!(y0, [0.0, 0.0, 0.0]);
}
