# A weighted mixture with hash splits (topomesh.data.corpus.CorpusSource). Null a source to leave it
# out (data.source.sources.pybullet=null); the shared real meshes are held out whole (Topo-Bench-mini).
_target_: topomesh.data.corpus.CorpusSource
val_fraction: 0.02
test_fraction: 0.05
test_split: test   # "train": the test loader serves the training items (the train / held-out gap)
prepare_splits: null   # or e.g. [test]: remesh and list only those splits' items (eval.py sets [test])
sources:
  cad:
    weight: 1.0
    source:
      _target_: topomesh.data.sources.ProceduralSource
      num_shapes: 3000
      seed: ${seed}
      kinds: null      # every family of topomesh.data.procedural.KINDS
  pybullet:
    weight: 1.0
    source:
      _target_: topomesh.data.corpus.PyBulletSource
      root: ${oc.env:TOPOMESH_PYBULLET_OBJECTS,null}   # null: the installed pybullet wheel's objects
      limit: null
  shared:
    split: test
    source:
      _target_: topomesh.data.sources.MeshFolderSource
      root: ${paths.meshes_dir}
      include: null
