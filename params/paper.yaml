# The paper's full scale, for a bigger machine or a cluster (Snakemake's SLURM executor runs the
# same rules as jobs). Overrides params/default.yaml.
profile: paper
reports_dir: results/paper/reports
timeout: 36000
threads: 16
map:
  size: 128
  crop_px: 256
  seed: 7
  source: synthetic
study:                        # every method on the same sampled maps (its own maps: seeds from map_seed)
  n_maps: 50
  map_size: 128
  crop_px: 256
  map_seed: 1000
  source: synthetic
  methods: [lazy, parallel, random]
  spread_methods: [lazy, random]
  spread_seeds: [1, 2, 3, 4]
  where: [street, anywhere]
  n_batches: 16            # per placement rule (street / anywhere); -j2 runs two at once
  k: 3
  eps: 0.01
  max_sensors: 200
calibration:                  # `snakemake -j2 calibration`: the map scale against the paper's numbers
  crops: [128, 256, 384, 512]    # crop_px candidates (1 m source pixels per side), multiples of map_size
  n_maps: 50
  map_size: 128
  map_seed: 2000
  masks: null                 # a folder of Massachusetts-style masks: calibrated beside the synthetic maps
  real: osm:helsinki,kotka     # real footprints (OSM extracts at 1 m) beside the synthetic maps; null: off
  real_n_maps: null            # maps per scale of the real source (null: n_maps)
  methods: [lazy, parallel, random]
  n_batches: 8                # per scale
  k: 3
  eps: 0.01
  max_sensors: 200
  sensitivity_maps: 20
surrogate:                    # the paper's sizes: D_0 25,202, D_eps 11,924, D_+ 24,697 samples (a GPU)
  map_size: 128
  crop_px: 256
  source: synthetic
  target: 0.99
  max_sensors: 200
  val_fraction: 0.1
  split_seed: 0
  datasets:                   # about 95 samples per map at this scale (measured on the default profile)
    d0: {eps: 0.0, n_maps: 265, map_seed: 5000}
    deps: {eps: 0.05, n_maps: 125, map_seed: 6000}
  plus_seed: 0
  train:
    model: paper              # 12,702,628 parameters
    epochs: 30
    batch_size: 8
    lr: 0.001
    seed: 0
    val_eps: 0.01
    norm: sample              # targets over each sample's RMS G_3 first (rankings unchanged), or global
    max_train: null
    channels_last: true
    bf16: true
  torch_threads: 16
  study_batches: 8
  example_eps: 0.01
notebooks:
  visibility:
    size_2d: 128
    map_size: 128
    crop_px: 256
    n_maps: 50
    sensors_per_map: 20
  bounds:
    map_size: 48
    crop_px: 96
    trials: 20000
    n_candidates: 60
    l_max: 8
    n_max: 16
    eps_values: [0.0, 0.01, 0.05]
    min_candidates: 32
    milp_time_limit: 3600
  study:
    alpha: 0.05
  calibration:
    alpha: 0.05
  geometry:
    n_samples: 5000              # X: samples drawn uniformly from each dataset
    n_boot: 200                 # bootstrap resamples for the intervals
    seed: 0
    labels_view: true
