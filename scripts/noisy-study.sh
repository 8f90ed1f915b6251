#!/usr/bin/env bash
# The noisy outcome study of docs/scenarios.md: each of the seven shipped scenarios with a goal
# and every barrier on (Fig. 5 adaptive, Fig. 6a, Fig. 6b, Fig. 7 with robot CBFs, Fig. 10,
# hardware, team of four), 16 seeds each (0-15), with 1 mm / 2 mrad state-estimate noise.
#
#   scripts/noisy-study.sh OUT [--set KEY=LO:HI:N ...]
#
# OUT gets one `loco-manip sweep` directory a scenario (sweep.csv, sweep_summary.json). Extra
# `--set` arguments go to every sweep, e.g. `--set planner.contact_lag_s=0.05:0.05:1` (a sweep
# takes numeric ranges only). For the ideal-fidelity variant, set SCENARIO_DIR to a copy of
# scenarios/ with `fidelity = "ideal"` in each file. LOCO_MANIP names the binary (default:
# target/release/loco-manip; build it first with `cargo build --release -p loco-manip-app`).
# Summarise with `python3 scripts/study-summary.py OUT [OUT2 ...]`. About 5 minutes on 2 cores
# at full fidelity.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
out="${1:?usage: noisy-study.sh OUT [--set KEY=LO:HI:N ...]}"
shift
bin="${LOCO_MANIP:-$root/target/release/loco-manip}"
dir="${SCENARIO_DIR:-$root/scenarios}"
[ -x "$bin" ] || { echo "no binary at $bin: cargo build --release -p loco-manip-app" >&2; exit 2; }
mkdir -p "$out"
for s in paper_fig5_adaptive paper_fig6_config_a paper_fig6_config_b paper_fig7_robot_cbf \
         paper_fig10_dynamic paper_hardware team_of_four; do
  "$bin" sweep "$dir/$s.toml" --set seed=0:15:16 --set sim.position_noise_std_m=0.001:0.001:1 \
    --set sim.yaw_noise_std_rad=0.002:0.002:1 "$@" --out "$out/$s" > "$out/$s.log" 2>&1 \
    || { echo "sweep of $s failed: see $out/$s.log" >&2; exit 1; }
done
echo "done: python3 $root/scripts/study-summary.py $out"
