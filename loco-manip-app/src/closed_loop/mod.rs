//! The loop: wires the planner, the robots and the plant together at their rates and records
//! the run.

pub mod full;
pub mod record;
pub mod run;

pub use record::{
    Collisions, PlannerStats, RobotMpcStats, RobotRecord, RunLog, Summary, TickRecord, TimeStats,
};
pub use run::{planner_layout, run_scenario, RunError, RunOptions};
