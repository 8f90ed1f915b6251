//! What a closed-loop run records: one [`TickRecord`] per planner tick and the run's
//! [`Summary`] (the `summary.json` of SCENARIOS.md).

use serde::Serialize;

/// One robot at one planner tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RobotRecord {
    /// Force the planner commanded (N).
    pub force_cmd_n: f64,
    /// The plan's force before the command's clamp at zero (N; not written to
    /// `trajectory.csv`): what a hard force bound keeps in `[0, F_max]`.
    pub force_plan_n: f64,
    /// Contact force measured at the object (N): equal to the command at `ideal` fidelity.
    pub force_meas_n: f64,
    /// Commanded contact coordinate `d_i` along the face (m).
    pub d_m: f64,
    /// Commanded contact point in the world (m).
    pub contact_world: [f64; 2],
    /// The robot's pose: centre (m) and yaw (rad).
    pub pose: [f64; 3],
    /// Exact signed distance from the robot's footprint to the nearest obstacle (m).
    pub clearance_m: f64,
    /// Sum of the robot's ground reaction forces (world, N); zero at `ideal` fidelity.
    pub grf_n: [f64; 3],
    /// Trunk height (m), roll and pitch (rad) at `full` fidelity; the nominal height and zero
    /// tilt at `ideal` fidelity. A robot has fallen below half its height or past 45 degrees.
    pub trunk_height_tilt: [f64; 3],
}

/// Everything recorded at one planner tick.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TickRecord {
    /// Time (s).
    pub t: f64,
    /// Object pose `[x, y, yaw]` of the footprint centre `p` (true, not the estimate).
    pub q: [f64; 3],
    /// Object velocity `[vx, vy, omega]` (world frame).
    pub qdot: [f64; 3],
    /// Each robot.
    pub robots: Vec<RobotRecord>,
    /// Each obstacle's position (m).
    pub obstacles: Vec<[f64; 2]>,
    /// Wall time of the planner tick (ms).
    pub solve_ms: f64,
    /// SQP iterations of the tick.
    pub iterations: usize,
    /// Whether the tick's solve failed (previous plan kept).
    pub failed: bool,
    /// Step length of the tick's last SQP iteration (1 = full step, 0 = step rejected).
    pub step_length: f64,
    /// Whether the adaptive law was frozen at this tick because the plan was blocked (SPEC 3.5).
    pub adaptation_frozen: bool,
    /// Adaptation estimate `[m, I_p, m r_Gx, m r_Gy, F_x, F_y, M_z]` (deviation from nominal
    /// for the inertial entries, magnitudes for the friction entries).
    pub psi_hat: [f64; 7],
    /// Tracking error `s` of the adaptive law.
    pub s: [f64; 3],
    /// Exact signed distance from the object's footprint to the nearest obstacle (m).
    pub clearance_object_m: f64,
    /// Object barrier value `min_j |O_j - p| - R_jm` (m): what the planner's CBF keeps >= 0.
    pub barrier_object_m: f64,
    /// Robot barrier values `min_j |O_j - Rc_i| - R_jr` (m), one per robot.
    pub barrier_robots_m: Vec<f64>,
}

/// Median, 99th percentile and maximum of a set of durations (ms).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TimeStats {
    /// Median.
    pub median: f64,
    /// 99th percentile (nearest rank).
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

impl TimeStats {
    /// Statistics of `values`; `None` when there are none.
    pub fn of(values: &[f64]) -> Option<TimeStats> {
        if values.is_empty() {
            return None;
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let rank = |p: f64| v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Some(TimeStats {
            median: rank(0.5),
            p99: rank(0.99),
            max: v[v.len() - 1],
        })
    }
}

/// Contact events the physics reported: an event is the start of a contact.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
pub struct Collisions {
    /// Object-obstacle contacts.
    pub object_obstacle: usize,
    /// Robot-obstacle contacts.
    pub robot_obstacle: usize,
    /// Robot-robot contacts (`full` fidelity).
    pub robot_robot: usize,
    /// A robot's body (not its pushing pad) running into the object (`full` fidelity).
    pub robot_object: usize,
}

/// The planner's share of the summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlannerStats {
    /// Planner ticks.
    pub ticks: usize,
    /// Tick wall times (ms); `null` without ticks.
    pub solve_ms: Option<TimeStats>,
    /// Ticks whose solve failed (the previous plan was kept).
    pub failures: usize,
}

/// The robot controllers' share of the summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobotMpcStats {
    /// Loco-manipulation MPC solves (0 at `ideal` fidelity: no robot controllers run).
    pub solves: usize,
    /// Robots that fell (trunk below half its height or tilted past 45 degrees); a fallen
    /// robot stays where it fell for the rest of the run.
    pub robots_fallen: usize,
    /// Solve wall times (ms); `null` without solves.
    pub solve_ms: Option<TimeStats>,
    /// Failed solves.
    pub failures: usize,
}

/// `summary.json` (SCENARIOS.md), with a few extra fields.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// `"ideal"` or `"full"`.
    pub fidelity: String,
    /// The object stayed within both goal tolerances for 1 s before the end.
    pub reached_goal: bool,
    /// When that 1 s began (s); `null` otherwise.
    pub time_to_goal_s: Option<f64>,
    /// Final distance of `p` from the goal (m).
    pub final_position_error_m: f64,
    /// Final wrapped yaw error (rad).
    pub final_yaw_error_rad: f64,
    /// Length of the path of `p` (m).
    pub path_length_m: f64,
    /// Least exact signed distance object-obstacle over the run (m; negative: overlap).
    pub min_clearance_object_m: f64,
    /// Least exact signed distance robot-obstacle over the run, per robot (m).
    pub min_clearance_robots_m: Vec<f64>,
    /// Least object barrier value `|O_j - p| - R_jm` over the run (m).
    pub min_barrier_object_m: f64,
    /// Least robot barrier value `|O_j - Rc_i| - R_jr` over the run, per robot (m).
    pub min_barrier_robots_m: Vec<f64>,
    /// Contact events.
    pub collisions: Collisions,
    /// Planner statistics.
    pub planner: PlannerStats,
    /// Robot controller statistics.
    pub robot_mpc: RobotMpcStats,
    /// Final adaptation estimate `[m, I_p, m r_Gx, m r_Gy, F_x, F_y, M_z]`.
    pub psi_hat_final: Vec<f64>,
    /// Simulated time (s).
    pub simulated_s: f64,
    /// Wall time of the run (s).
    pub wall_s: f64,
    /// `simulated_s / wall_s`.
    pub real_time_factor: f64,
    /// Why the run stopped before its end (its simulation diverged), written only then.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stopped: Option<String>,
}

/// A finished run: its records and summary, with the geometry a figure needs.
#[derive(Debug, Clone, PartialEq)]
pub struct RunLog {
    /// Per-tick records.
    pub ticks: Vec<TickRecord>,
    /// The summary.
    pub summary: Summary,
    /// Object footprint length and width (m).
    pub object_size_m: [f64; 2],
    /// Robot footprints (length, width) (m), one per robot.
    pub robot_sizes_m: Vec<[f64; 2]>,
    /// Robot model names ("aliengo", ...), one per robot.
    pub robot_names: Vec<String>,
    /// Physical obstacle radii (m).
    pub obstacle_radii_m: Vec<f64>,
    /// Object barrier radii `R_jm` (m).
    pub obstacle_barrier_radii_m: Vec<f64>,
    /// Start pose.
    pub start: [f64; 3],
    /// Goal pose.
    pub goal: [f64; 3],
    /// Goal position tolerance (m).
    pub goal_tolerance_m: f64,
    /// Each robot's footholds (touchdown points, world, m); empty at `ideal` fidelity.
    pub footholds: Vec<Vec<[f64; 2]>>,
}
