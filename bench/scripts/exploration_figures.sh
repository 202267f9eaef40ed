#!/usr/bin/env bash
# The exploration figures of the README: both planners (aif, frontier) on the shipped
# worlds, lock-step (each run reproducible from its seed), one run at a time.
#   bash bench/scripts/exploration_figures.sh [OUT_DIR]   (default target/exploration)
# Prints one markdown table: floor seen, distance driven to 80 % and 90 % of the
# reachable floor (from each run's coverage.csv), total distance, steps, how the run
# ended, collisions. Each run's results stay in OUT_DIR/<planner>_<world>_<robot>_<seed>.
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT="${1:-target/exploration}"
mkdir -p "$OUT"
cargo build --release -p aifnav --quiet
BIN=target/release/aifnav
run() { # planner world robot seed
  local d="$OUT/$1_$2_$3_$4"
  rm -rf "$d"
  "$BIN" explore --planner "$1" --world "$2" --robot "$3" --seed "$4" --quiet \
    --timeout 500 --out "$d" > "$d.log" 2>&1 || echo "run $d failed: see $d.log" >&2
}
for planner in aif frontier; do
  for seed in 1 2 3; do run "$planner" warehouse turtlebot3_waffle "$seed"; done
  run "$planner" house turtlebot3_waffle 1
  run "$planner" house turtlebot3_lds 1
  run "$planner" mini_warehouse turtlebot3_lds 1
done
python3 - "$OUT" <<'PY'
import csv, glob, json, os, sys
rows = []
for d in sorted(glob.glob(os.path.join(sys.argv[1], "*/"))):
    name = os.path.basename(d.rstrip("/"))
    try:
        j = json.load(open(os.path.join(d, "summary.json")))
    except (OSError, ValueError):
        continue
    planner = name.split("_", 1)[0]
    reach = j["reachable_m2"]
    d80 = d90 = None
    for r in csv.DictReader(open(os.path.join(d, "coverage.csv"))):
        c, x = float(r["covered_m2"]) / reach, float(r["distance_m"])
        if d80 is None and c >= 0.8:
            d80 = x
        if d90 is None and c >= 0.9:
            d90 = x
    ended = {"max_steps": "step limit", "max_distance": "distance limit"}.get(
        j["stop_reason"], j["stop_reason"])
    m = lambda v: "–" if v is None else f"{v:.0f} m"
    rows.append((j["world"], j["robot"], j["seed"], planner, f"{100 * j['coverage']:.1f} %",
                 m(d80), m(d90), f"{j['distance_m']:.0f} m", j["steps"], ended, j["collisions"]))
rows.sort()
print("| world | robot | seed | planner | floor seen | driven to 80 % | to 90 % | driven | steps | ended on | collisions |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for r in rows:
    print("| " + " | ".join(str(x) for x in r) + " |")
PY
