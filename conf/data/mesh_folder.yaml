# Any folder of meshes (obj, ply, stl, off, glb, gltf), remeshed once per (file hashes, res, remesher settings)
# into ${paths.cache_dir}: python train.py data=mesh_folder data.source.root=/path/to/meshes
defaults:
  - _base
  - source: mesh_folder
  - _self_
