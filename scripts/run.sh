#!/usr/bin/env bash
# The README's run command (after set-up). Until the node graph and the optimizer exist
# (issues 4 and 5) the most real thing there is: the exact hybrid simulator on the default
# double-spring robot, hopping on a half-sine test pulse, with its plot and a summary line.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
# shellcheck disable=SC1091
source scripts/env.sh
export MPLBACKEND=Agg
out="${OUT:-out/run}"
install/hopper_sim/lib/hopper_sim/simulate --model double --apex 0.3 --duration 5 --out "$out"
echo "plot: $out/simulation.png"
