#!/usr/bin/env bash
# The whole GPU run, as the third of three back-to-back device calls:
#   1. carry [.gpu/part00, .whl]      : mkdir -p /tmp/gpu && cp .gpu/part00 /tmp/gpu/ && cp -r .whl /tmp/gpu/ && echo staged
#   2. carry [.gpu/mitsuba.tar.xz]    : cp .gpu/mitsuba.tar.xz /tmp/gpu/ && echo staged
#   3. carry [.gpu/part01, .gpu/unpack.sh] : bash bench/gpu_run.sh
# (.gpu/ from ../shared/gpu/stage_warp.py and bench/peers/stage_mitsuba.py; .whl/ holds
# pure-Python wheels: array-api-compat, tqdm, colour-science, pytest and its needs.)
# Writes everything under $OUT (results JSON, logs).
set -u
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT"
source .gpu/unpack.sh || exit 1
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
    --target /tmp/site /tmp/gpu/.whl/*.whl >/dev/null 2>&1 || echo "wheel install failed"
if [ -f /tmp/gpu/mitsuba.tar.xz ] && [ ! -d /tmp/gpu/site/mitsuba ]; then
  tar -xJf /tmp/gpu/mitsuba.tar.xz -C /tmp/gpu/site
fi
export PYTHONPATH=/tmp/site:$PYTHONPATH
export PYTHONUNBUFFERED=1
{ nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv; python3 --version;
  python3 -c "import torch, numpy; print('torch', torch.__version__, 'numpy', numpy.__version__)"
  python3 -c "import mitsuba; print('mitsuba', mitsuba.__version__)"; } 2>&1 | tee "$OUT/machine.txt"
echo "== conformance tests on cuda:0"
timeout 200 python3 -m pytest -q -x -p no:cacheprovider -k "cuda" \
    tests/test_warp_slicer.py tests/test_ground_truth.py tests/test_phase.py 2>&1 | tail -25 | tee "$OUT/pytest_cuda.txt"
echo "== slicer bench"
timeout 240 python3 -m bench.gpu_slicer_bench --out "$OUT" 2>&1 | tee "$OUT/gpu_slicer.txt"
echo "== pathtrace vs mitsuba"
timeout 200 python3 -m bench.gpu_pathtrace_bench --out "$OUT" 2>&1 | tee "$OUT/gpu_pathtrace.txt"
echo "== done"
