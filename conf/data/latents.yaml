# The generator's training data: the items of a mesh data option (data.meshes, any of conf/data;
# pick it with data@data.meshes=<option>) encoded once by a Topo-VAE into the latent cache
# (<paths.cache_dir>/latents/<vae sha>-r<res>-<key>/, one file per item, resumable).
# The encoder input settings (meshes.points, num_points, seed, samples) should be the VAE's own.
defaults:
  - /data@meshes: procedural
  - _self_
_target_: topomesh.generation.datamodule.LatentDataModule
vae: null               # a topomesh.pretrained weights file; null: the shipped Topo-VAE
cache_dir: ${paths.cache_dir}
batch_size: 16
eval_batch_size: 16
num_workers: 0
ref_points: 2048        # points of each item's reference cloud (generation metrics)
encode_batch_size: 8
device: cpu             # where the VAE encodes (cuda on a GPU)
repeat: 1
classes: null           # null: the training split's labels
limit: null             # use at most this many items (procedural: generate this many)
seed: ${seed}
progress: true
meshes:
  points: samples       # the shipped VAE's encoder input
  samples: 8192
  progress: ${..progress}
