#!/usr/bin/env bash
# The test suite as two pytest processes, one per core: the geometry tests (pure
# computation: no broker, database or browser) beside all the others, which alone took
# about 30 minutes in turn on a 2-core machine. Arguments go to both. The geometry
# process's report follows the other's; the exit status fails if either fails.
set -uo pipefail
cd "$(dirname "$0")/.."
geometry_log="$(mktemp)"
trap 'rm -f "$geometry_log"' EXIT
python -m pytest tests/geometry "$@" >"$geometry_log" 2>&1 &
geometry_pid=$!
python -m pytest --ignore=tests/geometry "$@"
rest_status=$?
wait "$geometry_pid"
geometry_status=$?
echo "==================== tests/geometry ===================="
cat "$geometry_log"
echo "tests/geometry exit status ${geometry_status}, the other tests ${rest_status}"
[ "$rest_status" -eq 0 ] && [ "$geometry_status" -eq 0 ]
