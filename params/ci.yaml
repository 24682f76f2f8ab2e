# The CI profile: the whole DAG in a few minutes on 2 cores. Only what it changes from
# params/default.yaml (merged over it key by key); the map scale (map_scale_m) is the default's.
profile: ci
reports_dir: results/ci/reports
timeout: 600
threads: 1
map: {size: 48}
study:
  n_maps: 6
  map_size: 32
  spread_seeds: [1]
  n_batches: 2
  real: {n_maps: 4, n_batches: 1}
calibration:
  crops: [32, 64, 128]        # crop_px candidates, multiples of map_size
  n_maps: 4
  map_size: 32
  real_n_maps: null           # as many real maps as synthetic ones
  n_batches: 1
  sensitivity_maps: 2
surrogate:
  map_size: 32
  val_fraction: 0.25
  datasets:
    d0: {n_maps: 4}
    deps: {n_maps: 3}
  train:
    model: {down_blocks: [1, 1, 1, 1, 1, 1], up_blocks: [1, 1, 1, 1, 1, 1], bottleneck_layers: 1, growth_rate: 4,
            out_chans_first_conv: 8}
    max_train: null
    channels_last: false
  full:                       # surrogate_full at toy size: the tiny network, two epochs at most
    model: {down_blocks: [1, 1, 1, 1, 1, 1], up_blocks: [1, 1, 1, 1, 1, 1], bottleneck_layers: 1, growth_rate: 4,
            out_chans_first_conv: 8}
    max_epochs: 2
    patience: 1
  study_batches: 1
notebooks:
  visibility: {size_2d: 48, map_size: 48, n_maps: 2, sensors_per_map: 3}
  bounds:
    map_size: 24
    trials: 200
    n_candidates: 24
    l_max: 4
    n_max: 6
    eps_values: [0.0, 0.01]
    min_candidates: 12
    milp_time_limit: 60
  geometry: {n_samples: 40, n_boot: 50}
  examples: {spacing_maps: 6, spacing_sensors: 8}
