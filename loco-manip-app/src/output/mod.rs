//! Output files of a run (SCENARIOS.md): `summary.json`, `trajectory.csv` and figures.
pub mod files;

pub mod figures;

pub use figures::{write_comparison_figures, write_figures, FigureError};
