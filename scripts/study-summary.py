#!/usr/bin/env python3
"""Summarise noisy studies written by scripts/noisy-study.sh (plain Python 3, no packages).

    python3 scripts/study-summary.py OUT [OUT2 ...]

For each study directory: runs that reached the goal, their mean time to goal, obstacle
contacts (object and robots), robot-body touches of the object, the least robot and object
clearances; then per scenario reached/runs (mean time to goal) and touches; then the misses
with their final position and yaw errors.
"""
import csv
import glob
import os
import sys


def summarise(study):
    total = reached = contacts = touches = 0
    times, misses, per = [], [], {}
    least_robot = least_object = float("inf")
    for path in sorted(glob.glob(os.path.join(study, "*", "*", "sweep.csv"))):
        scenario = path.split(os.sep)[-3].replace("paper_", "")
        entry = per.setdefault(scenario, {"runs": 0, "reached": 0, "times": [], "touches": 0})
        for row in csv.DictReader(open(path)):
            total += 1
            entry["runs"] += 1
            if row["reached_goal"] == "true":
                reached += 1
                entry["reached"] += 1
                t = float(row["time_to_goal_s"])
                times.append(t)
                entry["times"].append(t)
            else:
                misses.append(
                    f"{scenario}#{row['seed']} ({float(row['final_position_error_m']):.2f} m, "
                    f"{float(row['final_yaw_error_rad']):.2f} rad)"
                )
            contacts += int(row["collisions_object"]) + int(row["collisions_robot"])
            touch = int(row.get("collisions_robot_object") or 0)
            touches += touch
            entry["touches"] += touch
            least_robot = min(least_robot, float(row["min_clearance_robots_m"]))
            least_object = min(least_object, float(row["min_clearance_object_m"]))
    if total == 0:
        print(f"{study}: no sweep.csv found")
        return
    mean = sum(times) / len(times) if times else float("nan")
    print(
        f"{study}: reached {reached}/{total}, mean time to goal {mean:.2f} s, obstacle contacts "
        f"{contacts}, robot-body touches of the object {touches}, least clearance robots "
        f"{least_robot:.3f} m, object {least_object:.3f} m"
    )
    for name, e in per.items():
        m = sum(e["times"]) / len(e["times"]) if e["times"] else float("nan")
        print(f"    {name}: {e['reached']}/{e['runs']} ({m:.1f} s), touches {e['touches']}")
    if misses:
        print("    misses: " + "; ".join(misses))


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    for study in sys.argv[1:]:
        summarise(study)
