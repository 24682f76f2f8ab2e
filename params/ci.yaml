# The CI profile: the whole DAG in a few minutes on 2 cores (overrides params/default.yaml).
profile: ci
reports_dir: results/ci/reports
timeout: 600
threads: 1
map:
  size: 48
  crop_px: 96
  seed: 7
  source: synthetic
study:                        # every method on the same sampled maps (its own maps: seeds from map_seed)
  n_maps: 6
  map_size: 32
  crop_px: 64
  map_seed: 1000
  source: synthetic
  methods: [lazy, parallel, random]
  spread_methods: [lazy, random]
  spread_seeds: [1]
  where: [street, anywhere]
  n_batches: 2            # per placement rule (street / anywhere); -j2 runs two at once
  k: 3
  eps: 0.01
  max_sensors: 200
calibration:                  # `snakemake -j2 calibration`: the map scale against the paper's numbers
  crops: [32, 64, 128]    # crop_px candidates (1 m source pixels per side), multiples of map_size
  n_maps: 4
  map_size: 32
  map_seed: 2000
  masks: null                 # a folder of Massachusetts-style masks: calibrated beside the synthetic maps
  real: osm:helsinki,kotka     # real footprints (OSM extracts at 1 m) beside the synthetic maps; null: off
  real_n_maps: null            # maps per scale of the real source (null: n_maps)
  methods: [lazy, parallel, random]
  n_batches: 1                # per scale
  k: 3
  eps: 0.01
  max_sensors: 200
  sensitivity_maps: 2
surrogate:
  map_size: 32
  crop_px: 64
  source: synthetic
  target: 0.99
  max_sensors: 200
  val_fraction: 0.25
  split_seed: 0
  datasets:
    d0: {eps: 0.0, n_maps: 4, map_seed: 5000}
    deps: {eps: 0.05, n_maps: 3, map_seed: 6000}
  plus_seed: 0
  train:
    model: {down_blocks: [1, 1, 1, 1, 1, 1], up_blocks: [1, 1, 1, 1, 1, 1], bottleneck_layers: 1, growth_rate: 4,
            out_chans_first_conv: 8}
    epochs: 2
    batch_size: 8
    lr: 0.001
    seed: 0
    val_eps: 0.01
    norm: sample              # targets over each sample's RMS G_3 first (rankings unchanged), or global
    max_train: null
    channels_last: false
    bf16: false
  torch_threads: 1
  study_batches: 1
  example_eps: 0.01
notebooks:
  visibility:
    size_2d: 48
    seed: 7
    map_size: 48
    crop_px: 96
    n_maps: 2
    sensors_per_map: 3
  bounds:
    map_size: 24
    crop_px: 48
    seed: 3
    k: 3
    trials: 200
    n_candidates: 24
    l_max: 4
    n_max: 6
    eps_values: [0.0, 0.01]
    min_candidates: 12
    min_target: 0.9
    milp_time_limit: 60
  examples:
    k: 3
    eps: 0.01
    target: 0.9
    max_sensors: 200
    place_seed: 0
  study:
    alpha: 0.05
  calibration:
    alpha: 0.05
  geometry:
    n_samples: 40              # X: samples drawn uniformly from each dataset
    n_boot: 50                 # bootstrap resamples for the intervals
    seed: 0
    labels_view: true
