#!/usr/bin/env bash
# One idempotent set-up of the hopper workspace on a machine without a ROS apt repository.
#
#   1. find a CPython 3.12 (the ROS 2 kilted wheels on PyPI are cp312 only),
#   2. create .venv and install the pinned requirements.lock into it (the venv prefix is the
#      ROS "underlay": the wheels put share/ and lib/ there),
#   3. rewrite the two build-machine paths baked into the wheels' CMake files,
#   4. colcon build the workspace into install/ and compile the simulator kernel and the
#      control loop (numba).
#
# Every step is skipped when its inputs have not changed (stamps in .venv/ and build/), so a
# second run with nothing changed takes a few seconds.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
venv="$root/.venv"
log() { printf '[setup] %s\n' "$*" >&2; }

# ---------------------------------------------------------------------------------------------
# 1. CPython 3.12
find_python() {
  local candidates=()
  [ -n "${HOPPER_PYTHON:-}" ] && candidates+=("$HOPPER_PYTHON")
  candidates+=(python3.12)
  local d
  for d in /root/.pyenv/versions/3.12* "${HOME:-/root}"/.pyenv/versions/3.12*; do
    [ -x "$d/bin/python3.12" ] && candidates+=("$d/bin/python3.12")
  done
  candidates+=(/usr/local/bin/python3.12 /usr/bin/python3.12 /opt/python/cp312-cp312/bin/python3.12)
  local c
  for c in "${candidates[@]}"; do
    # A pyenv shim named python3.12 may exist and refuse to run: check that it really runs 3.12.
    if "$c" -c 'import sys, venv; assert sys.version_info[:2] == (3, 12)' >/dev/null 2>&1; then
      "$c" -c 'import sys; print(sys.executable)'
      return 0
    fi
  done
  {
    echo "error: no working CPython 3.12 found. The ROS 2 wheels on PyPI are built for cp312 only."
    echo "Looked for: \$HOPPER_PYTHON, python3.12 on PATH, ~/.pyenv/versions/3.12*/bin/python3.12,"
    echo "/usr/local/bin/python3.12, /usr/bin/python3.12, /opt/python/cp312-cp312/bin/python3.12."
    echo "Install Python 3.12 with venv (e.g. 'pyenv install 3.12') or set HOPPER_PYTHON."
  } >&2
  return 1
}

# ---------------------------------------------------------------------------------------------
# 2. virtual environment with pinned packages
lock_hash="$(sha256sum requirements.lock | cut -d' ' -f1)"
if [ ! -x "$venv/bin/python" ] || [ "$(cat "$venv/.lock-hash" 2>/dev/null)" != "$lock_hash" ]; then
  py="$(find_python)"
  log "using $py"
  [ -x "$venv/bin/python" ] || "$py" -m venv "$venv"
  log "installing requirements.lock into .venv (pinned versions)"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    --no-warn-script-location -r requirements.lock 2> >(grep -v "is ignored: it is neither" >&2)
  rm -f "$venv/.cmake-fixed"
  echo "$lock_hash" > "$venv/.lock-hash"
fi

# ---------------------------------------------------------------------------------------------
# 3. CMake path fix: the wheels' exported CMake files name the manylinux build machine's Python.
if [ ! -f "$venv/.cmake-fixed" ]; then
  py_inc="$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
  np_inc="$("$venv/bin/python" -c 'import numpy; print(numpy.get_include())')"
  log "rewriting wheel CMake paths -> $py_inc, $np_inc"
  # (grep finds nothing when a reinstall left the files already rewritten: not an error)
  { grep -rlZ --include='*.cmake' '/opt/python/cp312-cp312' "$venv/share" 2>/dev/null || true; } |
    xargs -0 -r sed -i \
      -e "s#/opt/python/cp312-cp312/lib/python3.12/site-packages/numpy/_core/include#${np_inc}#g" \
      -e "s#/opt/python/cp312-cp312/include/python3.12#${py_inc}#g"
  touch "$venv/.cmake-fixed"
fi

# ---------------------------------------------------------------------------------------------
# 4. colcon build, skipped when no file under src/ changed since the last successful build
export PATH="$venv/bin:$PATH"
export AMENT_PREFIX_PATH="$venv"
export CMAKE_PREFIX_PATH="$venv"
src_hash="$(find src -type f -not -path '*/__pycache__/*' -not -name '*.pyc' -print0 | sort -z |
  xargs -0 sha256sum | sha256sum | cut -d' ' -f1)"
if [ ! -f install/setup.bash ] || [ "$(cat build/.src-hash 2>/dev/null)" != "$src_hash" ]; then
  log "colcon build"
  colcon build --symlink-install --event-handlers console_cohesion- \
    --cmake-args -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$venv/bin/python" >&2 ||
    { log "colcon build failed (see log/latest_build)"; exit 1; }
  # 5. compile the simulator's kernel, the estimator's period and the controller's law into
  #    numba's cache (beside their source), once per change
  log "compiling the simulator kernel and the control loop (numba cache)"
  bash -c 'source scripts/env.sh && python -m hopper_sim.fast && python -m hopper_control.compiled' ||
    { log "compiling the simulator kernel or the control loop failed"; exit 1; }
  echo "$src_hash" > build/.src-hash
fi
log "ready: source scripts/env.sh to use the workspace by hand"
