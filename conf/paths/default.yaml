# Where things live. Override any of these on the command line or with environment variables.
root_dir: ${oc.env:DRPOSE_ROOT,${drpose_root:}}
# The shared folder with the real data (CMU benchmark, Human3.6M calibration) sits beside the repo.
shared_dir: ${oc.env:DRPOSE_SHARED,${paths.root_dir}/../shared}
data_dir: ${paths.shared_dir}/data
# Public Human3.6M calibration carried in the package: the embedded default needs no download.
h36m_cameras: ${drpose_asset:h36m_cameras.json}
cache_dir: ${paths.root_dir}/.cache
log_dir: ${paths.root_dir}/outputs
output_dir: ${hydra:runtime.output_dir}
