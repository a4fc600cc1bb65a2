#!/usr/bin/env bash
# The `volgi bench --full` GPU run, as the third of three back-to-back device calls
# (calls 1 and 2 as in bench/gpu_run.sh):
#   3. carry [.gpu/part01, .gpu/unpack.sh, .gpu/volcache] : bash bench/gpu_full.sh [SCENES...]
# A later call on the same warm machine resumes it (Warp is unpacked by then):
#   4. carry [.gpu/volcache] : bash bench/gpu_full.sh [SCENES...]
# Results live in /tmp/full on the machine, seeded from the committed
# bench/results/h100/full/results.json so that finished rows are skipped; each call
# packs them into $OUT: the JSON/CSV/report/plots/contact sheets, and the reference
# images (NPY) that a CPU-side invocation needs to score peers run here (VTK).
# The per-run images stay behind: together they are larger than a call may return.
set -u
OUT=${OUT:-/tmp/out}
LIMIT=${LIMIT:-480}
mkdir -p "$OUT"
if [ ! -d /tmp/gpu/site/warp ]; then source .gpu/unpack.sh || exit 1; fi
if [ ! -d /tmp/site/tqdm ]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
      --target /tmp/site /tmp/gpu/.whl/*.whl >/dev/null 2>&1 || echo "wheel install failed"
fi
if [ -f /tmp/gpu/mitsuba.tar.xz ] && [ ! -d /tmp/gpu/site/mitsuba ]; then
  tar -xJf /tmp/gpu/mitsuba.tar.xz -C /tmp/gpu/site
fi
export PYTHONPATH=/tmp/site:/tmp/gpu/site:$PWD${PYTHONPATH:+:$PYTHONPATH}
export PYTHONUNBUFFERED=1
if [ ! -f /tmp/full/results.json ] && [ -f bench/results/h100/full/results.json ]; then
  mkdir -p /tmp/full && cp bench/results/h100/full/results.json /tmp/full/
fi
# file volumes decoded here (pyvista reads frog_tissues.vti; the GPU machine has no pyvista):
#   python -m bench.stage_volumes --dest .gpu/volcache   (carried with this call)
mkdir -p /tmp/full/cache && cp .gpu/volcache/*.npz /tmp/full/cache/ 2>/dev/null
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$OUT/machine.txt"
timeout "$LIMIT" python3 -m volgi.cli bench --full --backends warp-cuda torch-cuda \
    --sweep-mode axes --peers mitsuba vtk --no-progress --out /tmp/full "$@" 2>&1 \
    | tail -40 | tee "$OUT/full_log.txt"
( cd /tmp/full && tar -czf "$OUT/full_bench.tar.gz" results.json results.csv \
    $(ls report.md *.png results.journal.jsonl 2>/dev/null) )
( cd /tmp/full && tar -czf "$OUT/full_refs.tar.gz" $(ls images/*/ref_*.npy 2>/dev/null) )
ls -la "$OUT"
