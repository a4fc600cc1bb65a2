set -u
export PYTHONPATH=/tmp/site:/tmp/gpu/site
M="emission_absorption,single,shadowed,multiple,octaves,multiple_ec,two_stream,shadow_volume,diffusion,photon_grid"
A="--backend warp-cuda --volumes 256 --sizes 512 --slices 512 --light-buffer 256 --repeat 5 --methods $M"
rm -rf /tmp/oldtree && mkdir /tmp/oldtree && cp -r . /tmp/oldtree/ && cp abtmp/frame.py abtmp/slicer.py abtmp/shadow_volume.py /tmp/oldtree/gpu_warp/
nvidia-smi --query-gpu=name --format=csv > $OUT/machine.txt; cat .commit >> $OUT/machine.txt
for run in new1 old1 new2 old2; do
  case $run in new*) d=$PWD;; old*) d=/tmp/oldtree;; esac
  (cd $d && PYTHONPATH=$PYTHONPATH:$d timeout 120 python3 -m bench.scale $A --out $OUT/scale_$run > $OUT/scale_$run.txt 2>&1)
  echo "== $run"; grep -A12 "frame/kernels" $OUT/scale_$run.txt | tail -11
done
