#!/usr/bin/env bash
# The `volgi bench --full` GPU run (a fourth device call right after bench/gpu_run.sh, on the
# same warm machine: Warp, Mitsuba and the wheels are already unpacked under /tmp/gpu).
# Resumable: results live in /tmp/full on the machine and are packed into $OUT each time.
set -u
OUT=${OUT:-/tmp/out}
LIMIT=${LIMIT:-480}
export PYTHONPATH=/tmp/site:/tmp/gpu/site:$PWD${PYTHONPATH:+:$PYTHONPATH}
export PYTHONUNBUFFERED=1
timeout "$LIMIT" python3 -m volgi.cli bench --full --backends warp-cuda torch-cuda \
    --sweep-mode axes --peers mitsuba --no-progress --out /tmp/full 2>&1 | tail -40
tar -czf "$OUT/full_bench.tar.gz" -C /tmp full
ls -la "$OUT"
