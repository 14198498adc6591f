root: ${oc.env:PROJECT_ROOT,${project_root:}}
cache_dir: ${oc.env:RETROSPECT_CACHE,${paths.root}/.cache/retrospect}
shared_data: ${oc.env:RETROSPECT_SHARED_DATA,${paths.root}/../shared/data}
output_dir: ${hydra:runtime.output_dir}
