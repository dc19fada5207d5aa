# where runs write (run folder from Hydra) and where generated / prepared data are cached
root_dir: ${hydra:runtime.cwd}
output_dir: ${hydra:runtime.output_dir}
log_dir: ${paths.root_dir}/outputs
cache_dir: ${oc.env:TOPOMESH_CACHE_DIR,${paths.root_dir}/outputs/cache}
# the real test meshes (../shared/meshes beside the checkout; TOPOMESH_MESHES overrides), read in place
meshes_dir: ${oc.env:TOPOMESH_MESHES,${paths.root_dir}/../shared/meshes}
