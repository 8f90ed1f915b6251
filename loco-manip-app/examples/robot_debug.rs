//! One simulated robot on its own: `robot_debug [a1|aliengo|go1] [stand|trot|walk] [speed m/s]
//! [seconds] [push N]` prints its state, ground forces and commanded forces every second
//! (`EVERY=<ms>` to change). Environment switches for studies: `WALL=1` (push a still wall
//! through the pad instead of feeling a constant push; prints the mean pad force each second),
//! `KICK=1` (start with a 0.2 m/s sideways, 0.5 rad/s roll kick), `WEIGHTS=w1,...,w12` and
//! `ALPHA=a` (the MPC's weights). The numbers of docs/controller.md came from it.
use loco_manip_app::controller::gait::GaitKind;
use loco_manip_app::controller::robot::{ControllerSettings, TrunkCommand};
use loco_manip_app::robots::{RobotKind, RobotModel};
use loco_manip_app::sim::quadruped::Quadruped;

/// Exits with status 2 and `message` (a bad argument or environment value).
fn refuse(message: String) -> ! {
    eprintln!("robot_debug: {message}");
    eprintln!(
        "usage: robot_debug [a1|aliengo|go1] [stand|trot|walk] [speed m/s] [seconds] [push N]"
    );
    std::process::exit(2)
}

/// Argument `i` as a finite number, `default` when it is absent.
fn number_arg(args: &[String], i: usize, what: &str, default: f64) -> f64 {
    match args.get(i) {
        None => default,
        Some(s) => match s.parse::<f64>() {
            Ok(v) if v.is_finite() => v,
            _ => refuse(format!("{what} `{s}`: expected a finite number")),
        },
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let kind = match args.get(1).map(|s| s.as_str()) {
        None | Some("a1") => RobotKind::A1,
        Some("aliengo") => RobotKind::Aliengo,
        Some("go1") => RobotKind::Go1,
        Some(other) => refuse(format!("model `{other}`: expected a1, aliengo or go1")),
    };
    let gait = match args.get(2).map(|s| s.as_str()) {
        None | Some("stand") => GaitKind::Stand,
        Some("trot") => GaitKind::Trot,
        Some("walk") => GaitKind::Walk,
        Some(other) => refuse(format!("gait `{other}`: expected stand, trot or walk")),
    };
    let v = number_arg(&args, 3, "speed", 0.0);
    let secs = number_arg(&args, 4, "seconds", 10.0);
    if !(0.0..=3600.0).contains(&secs) {
        refuse(format!("seconds {secs}: expected 0 to 3600"));
    }
    let push = number_arg(&args, 5, "push", 0.0);
    if args.len() > 6 {
        refuse(format!("unexpected argument `{}`", args[6]));
    }
    let dt = 0.001;
    let mut settings = ControllerSettings::for_robot(kind);
    settings = settings.with_gait(gait);
    if let Ok(w) = std::env::var("WEIGHTS") {
        let v: Vec<f64> = w
            .split(',')
            .map(|x| match x.trim().parse::<f64>() {
                Ok(v) if v.is_finite() => v,
                _ => refuse(format!("WEIGHTS entry `{x}`: expected a finite number")),
            })
            .collect();
        let n = settings.mpc.weights.len();
        if v.len() != n {
            refuse(format!("WEIGHTS has {} entries, expected {n}", v.len()));
        }
        settings.mpc.weights.copy_from_slice(&v);
    }
    if let Ok(a) = std::env::var("ALPHA") {
        settings.mpc.alpha = match a.trim().parse::<f64>() {
            Ok(v) if v.is_finite() && v >= 0.0 => v,
            _ => refuse(format!("ALPHA `{a}`: expected a finite number >= 0")),
        };
    }
    let mut q = Quadruped::new(RobotModel::of(kind), settings, [0.0; 3], 0.8, dt, None);
    let every: usize = match std::env::var("EVERY") {
        Err(_) => 1000,
        Ok(e) => match e.trim().parse::<usize>() {
            Ok(v) if v >= 1 => v,
            _ => refuse(format!(
                "EVERY `{e}`: expected a whole number of milliseconds >= 1"
            )),
        },
    };
    let x_wall = q.front()[0];
    if std::env::var_os("KICK").is_some() {
        q.kick([0.0, 0.2, 0.0], [0.5, 0.0, 0.3]);
    }
    let mut meas: Vec<f64> = Vec::new();
    for i in 0..(secs / dt) as usize {
        let t = i as f64 * dt;
        let s = q.state();
        let cmd = TrunkCommand {
            position: [v * t, 0.0],
            velocity: [v, 0.0],
            push_force: [push, 0.0],
            push_normal: std::env::var_os("WALL").map(|_| [1.0, 0.0]),
            ..Default::default()
        };
        let front = q.front();
        let wall = std::env::var_os("WALL").is_some();
        let mut reaction = -push;
        if wall {
            use loco_manip_app::sim::robot_contact::*;
            let face = WorldFace {
                centre: [x_wall, 0.0],
                normal: [1.0, 0.0],
                tangent: [0.0, 1.0],
                half_extent: 0.25,
            };
            let fv = [s.velocity[0], s.velocity[1]];
            reaction = -face_contact(&FaceContactSettings::default(), &face, front, fv, [0.0; 2])
                .map_or(0.0, |c| c.force_n);
            meas.push(-reaction);
        }
        let ext = [loco_manip_app::sim::trunk::PointForce {
            point: [front[0], front[1], s.position[2]],
            force: [reaction, 0.0, 0.0],
        }];
        if let Some(Err(e)) = q.step(t, dt, &s, &cmd, &ext) {
            println!("t {t:.3} MPC failed: {e}");
        }
        if i % every == 0 {
            let g = q.body().last_ground_forces();
            println!(
                "t {t:5.2} p [{:7.4} {:7.4} {:7.4}] rpy [{:8.5} {:8.5} {:8.5}] v [{:6.3} {:6.3} {:6.3}] w [{:7.4} {:7.4} {:7.4}] fz [{:6.1} {:6.1} {:6.1} {:6.1}] fx [{:6.1} {:6.1} {:6.1} {:6.1}] cmd fx {:6.1} {:6.1} {:6.1} {:6.1}",
                s.position[0], s.position[1], s.position[2], s.rpy[0], s.rpy[1], s.rpy[2],
                s.velocity[0], s.velocity[1], s.velocity[2], s.omega[0], s.omega[1], s.omega[2],
                g[0][2], g[1][2], g[2][2], g[3][2], g[0][0], g[1][0], g[2][0], g[3][0],
                q.controller().ground_forces(t)[0][0], q.controller().ground_forces(t)[1][0], q.controller().ground_forces(t)[2][0], q.controller().ground_forces(t)[3][0]
            );
        }
        if q.fallen() {
            println!("fell at {t}");
            break;
        }
        if wall && i % 1000 == 999 {
            let m: f64 = meas.iter().sum::<f64>() / meas.len() as f64;
            println!("mean contact force over the last second {m:.2} N");
            meas.clear();
        }
    }
}
