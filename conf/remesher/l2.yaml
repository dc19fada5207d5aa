# Topo-Remesh with the L2 distance (the ablation: dilation rounds convex edges); eps in voxels.
# Every field but res and device also remeshes the training data and keys its cache (data/_base.yaml).
_target_: topomesh.remesh.pipeline.Remesher
res: ${oc.select:data.res,256}  # the data resolution when composed into train.yaml
distance: l2
eps: 0.75
device: cpu
crossing_iters: 4
surface: "true"  # on the input where it is closed and thick (docs/remesh.md); "envelope": eps outside it
