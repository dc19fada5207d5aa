# The training corpus: procedural CAD parts (class-labelled by family) + the pybullet wheel's objects,
# split by a hash of the item id; the shared real meshes form the held-out test set (Topo-Bench-mini).
#   python train.py data=corpus data.res=64
defaults:
  - _base
  - source: corpus
  - _self_
batch_size: 8
