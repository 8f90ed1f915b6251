//! Output files of a run (SCENARIOS.md): `summary.json`, `trajectory.csv` and figures.
