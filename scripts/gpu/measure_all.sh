#!/usr/bin/env bash
# Third call of a GPU session. The working tree and warp's library do not fit one call's 64 MiB, so:
# call 1 (carry .gpu-a): mkdir -p /root/gpu && cp .gpu-a/* /root/gpu/
# call 2 (carry .gpu-b): cat /root/gpu/warp.so.xz.00 .gpu-b/warp.so.xz.01 | xz -d > /root/gpu/warp.so
# call 3 (carry .gpu-c (warp's site-packages), .gpu-meshes (the three sharp CAD meshes), .gpu-pb and
# .gpu-snap (the baseline checkout)): this script. .gpu-c also holds the wheels of manifold3d and
# zstandard for the machine's Python 3.12, which it lacks:
#   pip download manifold3d zstandard --no-deps --python-version 312 --platform manylinux2014_x86_64 \
#     --platform manylinux_2_28_x86_64 --only-binary=:all: -d .gpu-c
# It installs warp, the baseline checkout (in /root/base) and the pybullet objects (in /root/pb),
# then the open issues' GPU measurements by priority, each only if its time cap still fits BUDGET
# seconds: training-step throughput (16), generation timing (19), 128^3 / 256^3 preparation (16),
# the 1024^3 remesh table (17; all four rows took 49 s on an H200). Everything lands in $OUT (job.log says what ran and its exit status).
# Usage: BUDGET=300 OUT=$OUT [STEPS="train gen prep remesh"] bash scripts/gpu/measure_all.sh (STEPS picks the
# parts; a second call on the warm machine skips the installs)
T0=$(date +%s)
B=${BUDGET:-300}
el() { echo $(( $(date +%s) - T0 )); }
log() { echo "[$(el)s] $*" | tee -a $OUT/job.log; }
fits() { [ $(( $(el) + $1 )) -le $B ]; }
ST=" ${STEPS:-train gen prep remesh} "
want() { [[ $ST == *" $1 "* ]]; }
[ -f /root/site/warp/bin/warp.so ] || { mkdir -p /root/site; tar -xJf .gpu-c/site.tar.xz -C /root/site; mv /root/gpu/warp.so /root/site/warp/bin/; }
# the procedural CAD parts need manifold3d and the records zstandard, which the machine lacks: their wheels
# (zips) travel in .gpu-c
for w in manifold3d zstandard; do
  ls .gpu-c/$w-*.whl >/dev/null 2>&1 && [ ! -d /root/site/$w ] && python3 -m zipfile -e .gpu-c/$w-*.whl /root/site
done
[ -d /root/meshes ] || cp -r .gpu-meshes/meshes /root/meshes
[ -d /root/base/src ] || { mkdir -p /root/base && tar -xJf .gpu-snap/base.tar.xz -C /root/base; }
[ -d /root/pb ] || { mkdir -p /root/pb && tar -xJf .gpu-pb/objs.tar.xz -C /root/pb; }
export PYTHONPATH=/root/site:$PWD/src TOPOMESH_PYBULLET_OBJECTS=/root/pb TOPOMESH_MESHES=/root/meshes TOPOMESH_CACHE_DIR=/root/cache PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total --format=csv > $OUT/gpu.txt
log setup done
want train && fits 150 && { timeout 150 python3 scripts/bench/train.py --device cuda --res 128 --configs baseline today new new_fp32 --baseline-src /root/base --steps 10 --warmup 3 --out $OUT/train_h100_128.json > $OUT/train_bench.log 2>&1; log train bench rc=$?; }
# the first run pays for CUDA's start and warp's kernel builds; the timed runs follow, at 32^3 and 64^3
if want gen; then
  fits 90 && { timeout 90 python3 -m topomesh.cli.generate /root/gen_warm --num 8 --device cuda --no-render > $OUT/generate_warm.log 2>&1; log generate warm rc=$?; }
  for r in 32 64; do fits 150 && { timeout 150 python3 -m topomesh.cli.generate /root/gen$r --res $r --num 64 --device cuda --no-render > $OUT/generate_$r.log 2>&1; log generate $r rc=$?; cp /root/gen$r/samples.json $OUT/generate_$r.json 2>/dev/null; }; done
fi
want prep && fits 120 && { timeout 120 python3 scripts/prepare_corpus.py --res 128 256 --device cuda --workers 14 --override data.source.sources.cad.source.num_shapes=60 data.source.sources.pybullet.source.limit=30 data.source.sources.shared=null --out $OUT/prepare_128_256.json > $OUT/prepare_128_256.log 2>&1; log prepare 128 256 rc=$?; }
want remesh && fits 120 && { timeout 120 python3 scripts/bench/remesh.py --device cuda --res 1024 --mesh-dir /root/meshes --meshes fandisk.obj featuretype.stl plate_holes.stl --l2 --repeats 3 --no-mesh2sdf --threads 8 --out $OUT --name remesh_cuda_1024 --dihedral $OUT/dihedral_1024.png > $OUT/remesh_1024.log 2>&1; log remesh1024 rc=$?; }
log end
