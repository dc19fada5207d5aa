# A folder made by topomesh-prepare (manifest.jsonl): python train.py data=prepared data.source.root=...
# data.res and every remesher setting must match the folder's settings.json
defaults:
  - _base
  - source: prepared
  - _self_
