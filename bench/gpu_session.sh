#!/usr/bin/env bash
# One GPU session's measurements, as back-to-back device calls (the machine stays warm
# ~30 s between them). Stage here first, into the git-ignored .gpu/ and .whl/:
#   python3 ../shared/gpu/stage_warp.py --version "$(.venv/bin/python -c 'import warp;print(warp.__version__)')"
#   python3 -m bench.stage_oidn;  python3 bench/peers/stage_mitsuba.py
#   python3 -m pip download --no-deps --only-binary=:all: --python-version 3.12 \
#       --implementation cp --platform manylinux_2_17_x86_64 -d .whl array-api-compat colour-science
#   git rev-parse --short=12 HEAD > .commit
# Fewest calls: `bash bench/gpu_bundle.sh pack`, then its header's calls (one per part, six at 28 MiB).
# Or (each call's carry stays under the 64 MiB a call may send, the tree included):
#   1. carry [.gpu/part00]                 : mkdir -p /tmp/gpu && cp .gpu/part00 /tmp/gpu/ && echo ok
#   2. carry [.gpu/pyoidn.tar.xz, .whl]    : mkdir -p /tmp/gpu/site && tar -xJf .gpu/pyoidn.tar.xz -C /tmp/gpu/site && cp -r .whl /tmp/gpu/whl && echo ok
#   3. carry [.gpu/mitsuba.tar.xz]         : cp .gpu/mitsuba.tar.xz /tmp/gpu/ && echo ok
#   4. carry [.gpu/part01, .gpu/unpack.sh, .commit] : STEPS="tests slicer torch" bash bench/gpu_session.sh
#   5. carry [.commit]                     : STEPS="pathtrace rival" bash bench/gpu_session.sh
#   6. carry [.commit]                     : STEPS="orbit" bash bench/gpu_session.sh
# A short session (11 minutes of device time): 1, then carry [.gpu/part01, .gpu/unpack.sh,
# .commit, .whl] : mkdir -p /tmp/gpu/whl && cp .whl/* /tmp/gpu/whl/ && STEPS="tests majorant" bash bench/gpu_session.sh
# Steps: tests (the whole CUDA-parametrised suite), slicer (kernel versions 1-3, every
# light-buffer method), torch (eager and CUDA-graph baseline), pathtrace (against
# Mitsuba cuda_ad_rgb, lookups counted in the kernel), rival (fast models against
# pathtrace+OIDN on CUDA), orbit (60-frame camera orbit, still and moving light:
# per-frame time, error and flicker), majorant (each majorant mode's lookups per sample
# and seconds on cloud 256^3, full depth and depth 1: why the grid with 9x fewer lookups
# ran 4x slower than the global majorant), resident (tests/test_resident.py on cuda:0), scale
# (bench.scale: build, new-light, frame and kernel time of every method over volume and image
# size, Mitsuba's load and render apart), hostprof (bench.host_profile: a frame's host
# time by function), benchoh (volgi bench on warp-cuda: the harness's overhead), benchprof
# (the same under cProfile), explorehttp (volgi_explore.latency_http: the explorer's setting
# to view over HTTP; carry .gpu/whl_explore, its server's wheels), plantime (the planner's
# warp-cuda time rows, the cuda time models refitted from them, and planning time per
# built-in scene on warp-cuda with that model; PLAN_TIMES_ONLY=1: the planning times alone,
# with the committed model), pytest (the tests PYTEST_ARGS names),
# benchsamp (volgi bench with its main thread's stack sampled: the overhead by function). `bench/gpu_full.sh` is the `volgi bench --full` call.
set -u
OUT=${OUT:-/tmp/out}
STEPS=${STEPS:-"tests slicer torch pathtrace rival orbit majorant"}
mkdir -p "$OUT"
if [ ! -d /tmp/gpu/site/warp ]; then source .gpu/unpack.sh || exit 1; fi
# byte-compiled at install, as pip does for a user: else every process compiles colour-science
# from source on import (5.3 s of a bench run's first metrics on an H100, 2026-12-24)
if [ ! -d /tmp/site/colour ]; then
  python3 -m pip install -q --no-index --no-deps --no-cache-dir --upgrade \
      --target /tmp/site /tmp/gpu/whl/*.whl >/dev/null 2>&1 || echo "wheel install failed"
fi
if [ -f /tmp/gpu/mitsuba.tar.xz ] && [ ! -d /tmp/gpu/site/mitsuba ]; then
  tar -xJf /tmp/gpu/mitsuba.tar.xz -C /tmp/gpu/site
fi
export PYTHONPATH=/tmp/site:/tmp/gpu/site:$PWD${PYTHONPATH:+:$PYTHONPATH}
export PYTHONUNBUFFERED=1
{ date -u; nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv; python3 --version
  echo "commit $(cat .commit 2>/dev/null || echo unknown)"
  python3 -c "import torch, numpy; print('torch', torch.__version__, 'numpy', numpy.__version__)"
  python3 -c "import warp; print('warp', warp.__version__)"
  python3 -c "import pyoidn; print('pyoidn ok')"
  python3 -c "import mitsuba; print('mitsuba', mitsuba.__version__)"; } 2>&1 | tee "$OUT/machine.txt"
step() { case " $STEPS " in *" $1 "*) return 0;; esac; return 1; }
if step tests; then
  echo "== conformance on cuda:0 (every test parametrised on cuda:0)"
  timeout ${T_TESTS:-240} python3 -m pytest -q -p no:cacheprovider -n ${T_WORKERS:-8} -k "cuda" tests \
      2>&1 | tail -25 | tee "$OUT/pytest_cuda.txt"
fi
if step pytest; then
  echo "== chosen tests on this machine: $PYTEST_ARGS"
  timeout ${T_PYTEST:-120} python3 -m pytest -q -p no:cacheprovider $PYTEST_ARGS \
      2>&1 | tail -15 | tee "$OUT/pytest_chosen.txt"
fi
if step majorant; then
  echo "== majorant modes: lookups and seconds (cloud 256^3, 512x512, 256 spp)"
  for depth in ${MAJ_DEPTHS:-full 1}; do
    md=""; [ "$depth" = 1 ] && md="--max-depth 1"
    timeout ${T_MAJ:-150} python3 -m bench.majorant_lookups --backend warp-cuda --scenes cloud \
        --volume 256 --size 512 --spp 256 --time $md --out "$OUT/majorant_$depth" \
        2>&1 | tee "$OUT/majorant_$depth.txt" | tail -8
  done
fi
if step resident; then
  echo "== the resident scene on cuda:0 (tests/test_resident.py, every method)"
  timeout ${T_RESIDENT:-240} python3 -m pytest -q -p no:cacheprovider tests/test_resident.py \
      tests/test_medium_check.py tests/test_diffusion_cg.py tests/test_diffusion.py \
      2>&1 | tail -15 | tee "$OUT/pytest_resident.txt"
fi
if step scale; then
  echo "== bench.scale: build, new light, frame and kernel time per method and size"
  timeout ${T_SCALE:-420} python3 -m bench.scale --backend warp-cuda --out "$OUT/scale" \
      ${SCALE_ARGS:---volumes 96,192,384,512 --sizes 256,512,1024 --mitsuba} \
      2>&1 | tee "$OUT/scale.txt" | tail -60
fi
if step hostprof; then
  echo "== bench.host_profile: each method's repeat frames under cProfile"
  timeout ${T_HOSTPROF:-200} python3 -m bench.host_profile --backend warp-cuda --out "$OUT/host_profile" \
      ${HOSTPROF_ARGS:-} 2>&1 | tee "$OUT/host_profile.txt" | tail -40
fi
if step benchoh; then
  echo "== volgi bench on warp-cuda: the harness's own overhead (report.md's timing lines)"
  timeout ${T_BENCH:-240} python3 -m volgi_cli.main bench ${BENCH_ARGS:-cloud sphere} --backends warp-cuda \
      --peers none --no-plots --no-progress --out "$OUT/bench" 2>&1 | tail -15 | tee "$OUT/bench.txt"
  grep -i "overhead" "$OUT/bench/report.md" | head -10
fi
if step benchsamp; then
  echo "== volgi bench on warp-cuda, its main thread sampled every 2 ms: where the overhead goes"
  timeout ${T_BENCH:-240} python3 -m bench.main_sampler --out "$OUT/bench_sampled" \
      --bench-args "${BENCH_ARGS:-cloud sphere} --backends warp-cuda --peers none --no-plots --no-progress --out $OUT/bench_samp" \
      2>&1 | tee "$OUT/bench_sampled.txt" | grep "bench: wall" | tee "$OUT/bench_samp.txt"
fi
if step benchprof; then
  echo "== volgi bench on warp-cuda under cProfile: where the harness's overhead goes"
  timeout ${T_BENCHPROF:-240} python3 -m cProfile -o "$OUT/bench_prof.prof" -m volgi_cli.main bench \
      ${BENCH_ARGS:-cloud sphere} --backends warp-cuda --peers none --no-plots --no-progress \
      --out "$OUT/bench_prof" 2>&1 | tail -3 | tee "$OUT/bench_prof.txt"
  python3 -c "import pstats; pstats.Stats('$OUT/bench_prof.prof').sort_stats('cumulative').print_stats(60)" \
      > "$OUT/bench_prof_top.txt" 2>&1
fi
if step explorehttp; then
  echo "== the explorer over HTTP on warp-cuda (no browser here): setting to view"
  [ -d .gpu/whl_explore ] && python3 -m pip install -q --no-index --no-deps \
      --target /tmp/site .gpu/whl_explore/*.whl >/dev/null 2>&1
  timeout ${T_EXPLORE:-200} python3 -m volgi_explore.latency_http --backend warp-cuda \
      ${EXPLORE_ARGS:---size 512 --slices 256 --methods shadowed multiple --moves 30} \
      --out "$OUT/explore_http.json" 2>&1 | tail -4 | tee "$OUT/explore_http.txt"
fi
if step plantime; then
  echo "== the planner on warp-cuda: time rows, the cuda time models refitted, planning time"
  mkdir -p "$OUT/planner_time"
  cp volgi/data/error_model.toml "$OUT/planner_time/error_model.toml"
  [ -n "${PLAN_TIMES_ONLY:-}" ] || timeout ${T_PLANROWS:-300} python3 -m bench.planner_rows --time-only --time-backends warp-cuda \
      --time-sizes ${PLAN_SIZES:-64,256,512} --builtins ${PLAN_BUILTINS:-cloud,head,slab,sphere,wax_back,wax_front} \
      -o "$OUT/planner_time/rows.json" \
      2>&1 | tail -6 | tee "$OUT/planner_time/rows.txt"
  [ -n "${PLAN_TIMES_ONLY:-}" ] || python3 -m bench.planner --refit-time cuda --gpu-time-rows "$OUT/planner_time/rows.json" \
      -o "$OUT/planner_time/error_model.toml" 2>&1 | tail -2
  timeout ${T_PLANS:-200} python3 -m bench.plan_times --backend warp-cuda \
      --error-model "$OUT/planner_time/error_model.toml" --budgets ${PLAN_BUDGETS:-0.1,0.05} \
      --scenes ${PLAN_BUILTINS:-cloud,head,slab,sphere,wax_back,wax_front} ${PLAN_AGAIN:+--again} ${PLAN_NO_CHECK:+--no-check} \
      --out "$OUT/planner_time" 2>&1 | tee "$OUT/planner_time/plan_times.txt" | tail -16
fi
if step slicer; then
  echo "== slicer bench (versions 1, 2, 3)"
  timeout ${T_SLICER:-300} python3 -m bench.gpu_slicer_bench --out "$OUT" ${SLICER_ARGS:-} \
      2>&1 | tee "$OUT/gpu_slicer.txt" | tail -60
fi
if step torch; then
  echo "== torch baseline (eager, CUDA graph)"
  timeout ${T_TORCH:-150} python3 -m bench.torch_baseline --out "$OUT" 2>&1 | tee "$OUT/torch_baseline.txt" | tail -20
fi
if step pathtrace; then
  echo "== path tracer vs mitsuba (majorant grid)"
  timeout ${T_PT:-150} python3 -m bench.gpu_pathtrace_bench --out "$OUT" ${PT_ARGS:-} 2>&1 | tee "$OUT/gpu_pathtrace.txt" | tail -30
fi
if step rival; then
  echo "== fast models vs the denoised path tracer"
  timeout ${T_RIVAL:-240} python3 -m bench.rival_bench --backend warp-cuda --out "$OUT/rival" --repeat 5 \
      ${RIVAL_ARGS:-} 2>&1 | tee "$OUT/rival.txt" | tail -30
  ls "$OUT/rival"
fi
if step orbit; then
  echo "== 60-frame orbit, still and moving light"
  timeout ${T_ORBIT:-300} python3 -m bench.orbit --backend warp-cuda --out "$OUT/orbit" \
      ${ORBIT_ARGS:---scenes cloud,wax_back --size 128 --frames 60 --ref-spp 1024} \
      2>&1 | tee "$OUT/orbit.txt" | tail -40
fi
echo "== done"
