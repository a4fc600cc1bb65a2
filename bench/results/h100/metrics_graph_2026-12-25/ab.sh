set -u
export PYTHONPATH=/tmp/site:/tmp/gpu/site:$PWD PYTHONUNBUFFERED=1
{ nvidia-smi --query-gpu=name --format=csv; cat .commit; } > $OUT/machine.txt
timeout 150 python3 -m pytest -q -p no:cacheprovider tests/test_bench_metrics_pace.py -rs 2>&1 | tail -4 > $OUT/pytest.txt; cat $OUT/pytest.txt
B="cloud head slab sphere wax_front --backends warp-cuda --peers none --no-plots --no-progress"
for run in warm g1 g0; do
  case $run in g0*) G=0;; *) G=1;; esac
  VOLGI_METRICS_GRAPH=$G timeout 150 python3 -m bench.main_sampler --out $OUT/sampled_$run --bench-args "$B --out /tmp/bench_$run" > $OUT/sampled_$run.txt 2>&1
  cp /tmp/bench_$run/report.md $OUT/report_$run.md 2>/dev/null
  echo "== $run (graph $G)"; grep "bench: wall" $OUT/sampled_$run.txt | tail -1; grep -i "overhead" /tmp/bench_$run/report.md | head -2
done
