# The 1,000 random objects inside the pybullet wheel (zlib licence), remeshed at data.res into
# ${paths.cache_dir}: python train.py data=pybullet (needs pip install 'topomesh[pybullet]')
defaults:
  - _base
  - source: pybullet
  - _self_
