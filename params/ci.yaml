# The CI profile: the whole DAG in minutes on 2 cores.
profile: ci
threads: 1
map:
  size: 48
  crop_px: 96
  seed: 7
  source: synthetic
k: 3
