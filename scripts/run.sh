#!/usr/bin/env bash
# The README's run command (after set-up):
#   1. reproduce: optimal hops of both robots at 0.1-0.5 m, Table I, eigenvalues, report
#      (out/run/reproduce/report.md, results.json, figures, trajectory files);
#   2. bringup: the double-spring robot at 0.3 m for 30 hops over real ROS 2 processes
#      (simulator in lockstep, estimator, controller, monitor), the robot simulated as built
#      (dampings x1.5, series spring x0.9) while the controllers believe the model: the apex
#      regulator holds the height; a 5 mm kick every third apex gives the monitor's fit of
#      the regulated loop its spread. With its summary.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
# shellcheck disable=SC1091
source scripts/env.sh
export MPLBACKEND=Agg
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$((100 + $$ % 100))}"
out="${OUT:-out/run}"
install/hopper_planning/lib/hopper_planning/reproduce --out "$out/reproduce"
config=install/hopper_description/share/hopper_description/config
install/hopper_bringup/lib/hopper_bringup/bringup --model double --clearance 0.3 --hops 30 \
  --robot-params "$config/double_spring_as_built.yaml" --perturb-every 3 \
  --mode lockstep --trajectory-dir "$out/reproduce/trajectories" --json "$out/bringup.json"
echo "report: $out/reproduce/report.md   summary: $out/bringup.json"
