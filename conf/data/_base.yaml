# Shared settings of every data option (data=procedural|mesh_folder|prepared|thingi10k pick the source)
_target_: topomesh.data.datamodule.MeshDataModule
res: 64
limit: null        # use at most this many items (sorted by id; procedural: generate this many)
remesher: ${remesher}      # the remesher group: every setting of it (distance, eps, crossing_iters, ...)
                           # remeshes the items and keys the cache; its res is replaced by data.res
cache_dir: ${paths.cache_dir}
batch_size: 2
eval_batch_size: 1
num_workers: 0
pin_memory: false   # true on a GPU: batches in page-locked memory, copied asynchronously
points: samples    # encoder input: dense surface samples + normals (several per voxel, so the per-voxel
                   # attention trains), or "vertices": the remeshed mesh vertices (the paper; ~1 per voxel here)
num_points: null   # subsample the encoder points to at most this many
samples: 16384     # surface samples stored per prepared item
samples_res: null  # or a resolution: above it, samples grow as (res / samples_res)^2 (the same samples per
                   # surface voxel; the encoder's voxels are those that get a sample)
eval_points: 4096
num_val: 2
num_test: 2
holdout: true      # false: val / test are the first training items (overfitting checks)
repeat: 1          # training items per epoch = repeat x training set
seed: ${seed}
prepare_workers: 0
progress: true     # progress bar while remeshing
