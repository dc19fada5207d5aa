_target_: topomesh.data.sources.MeshFolderSource
root: ???
include: null    # glob patterns relative to root (e.g. [fandisk.obj, "cad/*.stl"]); null: every mesh file
