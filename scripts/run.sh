#!/usr/bin/env bash
# The README's run command (after set-up): the main job that exists today.
#   1. reproduce: optimal hops of both robots at 0.1-0.5 m, Table I, eigenvalues, report
#      (out/run/reproduce/report.md, results.json, figures, trajectory files);
#   2. playback: the double-spring robot's 0.3 m trajectory played back open loop for 20 hops
#      in the exact hybrid simulator, from an apex 2 cm too high (out/run/playback).
# The ROS node graph (issue 5) will replace step 2 with the bringup over real processes.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
# shellcheck disable=SC1091
source scripts/env.sh
export MPLBACKEND=Agg
out="${OUT:-out/run}"
install/hopper_control/lib/hopper_control/reproduce --out "$out/reproduce"
install/hopper_control/lib/hopper_control/playback \
  --trajectory "$out/reproduce/trajectories/double_0.30.npz" --hops 20 --perturb 0.02 \
  --out "$out/playback"
echo "report: $out/reproduce/report.md   plot: $out/playback/simulation.png"
