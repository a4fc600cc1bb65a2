#!/usr/bin/env bash
# The `volgi bench --full` GPU run, as the third of three back-to-back device calls
# (calls 1 and 2 as in bench/gpu_run.sh):
#   3. carry [.gpu/part01, .gpu/unpack.sh, .gpu/volcache] : bash bench/gpu_full.sh SCENES...
# A later call on the same warm machine resumes it (Warp is unpacked by then):
#   4. carry [.gpu/volcache] : bash bench/gpu_full.sh SCENES...
# Results live in /tmp/full on the machine, seeded from the committed
# bench/results/h100/full/results.json so that finished rows are skipped (rows of a
# named scene that ran on another card are dropped, so that each scene's rows come
# from one card). When the run is done and time is left, the scenes of REF_SCENES
# (finished earlier, their images gone with that machine) get their references
# rendered again into /tmp/refs, apart from the results, for the CPU-side VTK run.
# Each call packs into $OUT the JSON/CSV/report/plots/contact sheets and the
# reference images (NPY); the per-run images stay behind: together they are larger
# than a call may return.
set -u
OUT=${OUT:-/tmp/out}
BUDGET=${BUDGET:-540}          # seconds this script may take in all
REF_SCENES=${REF_SCENES:-}
BACKENDS=${BACKENDS:-warp-cuda torch-cuda}
T0=$SECONDS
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
CARD=$(nvidia-smi --query-gpu=name --format=csv,noheader | head -1)
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$OUT/machine.txt"
if [ ! -f /tmp/full/results.json ] && [ -f bench/results/h100/full/results.json ]; then
  mkdir -p /tmp/full && cp bench/results/h100/full/results.json /tmp/full/
  python3 - "$CARD" "$@" <<'EOF'
import json, sys
card, scenes = sys.argv[1], set(sys.argv[2:])
path = "/tmp/full/results.json"
doc = json.load(open(path))
gpu = {}
for r in doc["rows"]:
    if r.get("backend") in ("warp-cuda", "torch-cuda") and r.get("status") == "ok":
        gpu.setdefault(r["scene"], set()).add(r.get("device"))
drop = {s for s in scenes if gpu.get(s) and card not in gpu[s]}
doc["rows"] = [r for r in doc["rows"] if r["scene"] not in drop]
json.dump(doc, open(path, "w"), indent=1)
print(f"seeded /tmp/full; card {card}; rows of {sorted(drop) or 'no scene'} dropped (other card)")
EOF
fi
# file volumes decoded here (pyvista reads frog_tissues.vti; the GPU machine has no pyvista):
#   python -m bench.stage_volumes --dest .gpu/volcache   (carried with this call)
mkdir -p /tmp/full/cache && cp .gpu/volcache/*.npz /tmp/full/cache/ 2>/dev/null
left=$((BUDGET - (SECONDS - T0) - 30))
set -o pipefail
timeout "$left" python3 -m volgi_cli bench --full --backends $BACKENDS \
    --sweep-mode axes --peers mitsuba vtk --no-progress --out /tmp/full "$@" 2>&1 \
    | tail -40 | tee "$OUT/full_log.txt"
rc=$?
set +o pipefail
echo "bench exit $rc after $((SECONDS - T0)) s"
left=$((BUDGET - (SECONDS - T0) - 30))
if [ "$rc" = 0 ] && [ -n "$REF_SCENES" ] && [ "$left" -gt 60 ]; then
  timeout "$left" python3 -m volgi_cli bench $REF_SCENES --full --methods none --backends none \
      --peers vtk --no-progress --no-plots --out /tmp/refs 2>&1 | tail -5 | tee "$OUT/refs_log.txt"
fi
( cd /tmp/full && tar -czf "$OUT/full_bench.tar.gz" results.json results.csv \
    $(ls report.md *.png results.journal.jsonl 2>/dev/null) )
( cd /tmp && tar -czf "$OUT/full_refs.tar.gz" $(ls full/images/*/ref_*.npy refs/images/*/ref_*.npy \
    refs/results.json 2>/dev/null) )
ls -la "$OUT"
