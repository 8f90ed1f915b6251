//! Output files of a run (SCENARIOS.md): `summary.json`, `trajectory.csv`, figures and the
//! playback page `animation.html`.
pub mod animation;
pub mod figures;
pub mod files;

pub use animation::{animation_data, animation_html, write_animation, AnimationData};
pub use figures::{write_comparison_figures, write_figures, FigureError};
