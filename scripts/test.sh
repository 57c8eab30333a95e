#!/usr/bin/env bash
# The README's test command (after set-up): every package's own tests through colcon test
# (including the ruff check of the whole tree), then the system tests in tests/.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
# shellcheck disable=SC1091
source scripts/env.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export MPLBACKEND=Agg
export PYTHONDONTWRITEBYTECODE=1

status=0
echo "=== colcon test (package tests) ==="
colcon test --event-handlers console_direct+ --return-code-on-test-failure \
  --pytest-args -q -p no:cacheprovider || status=1
colcon test-result --verbose || status=1

echo "=== system tests (tests/) ==="
python -m pytest tests -q -rs -p no:cacheprovider --junitxml=build/system-tests.xml || status=1

if [ "$status" -ne 0 ]; then
  echo "TESTS FAILED" >&2
else
  echo "ALL TESTS PASSED"
fi
exit "$status"
