# The paper's full scale, for a bigger machine or a cluster (Snakemake's SLURM executor runs the
# same rules as jobs). Only what it changes from params/default.yaml (merged over it key by key).
profile: paper
reports_dir: results/paper/reports
timeout: 36000
threads: 16
study:
  spread_seeds: [1, 2, 3, 4]
  n_batches: 50               # one map per job (a cluster runs them side by side; the profile groups them)
  real: {n_batches: 50}
calibration: {real_n_maps: null, n_batches: 50, sensitivity_maps: 20}
surrogate:                    # the paper's sizes: D_0 25,202, D_eps 11,924, D_+ 24,697 samples (a GPU)
  val_fraction: 0.1
  datasets:                   # about 95 samples per map at this scale (measured on the default profile)
    d0: {n_maps: 265}
    deps: {n_maps: 125}
  train: {model: paper, epochs: 30, max_train: null, bf16: true}   # 12,702,628 parameters
  torch_threads: 16
  study_batches: 50
notebooks:
  visibility: {size_2d: 128, n_maps: 50, sensors_per_map: 20}
  bounds: {map_size: 48, trials: 20000, n_candidates: 60, l_max: 8, n_max: 16, min_candidates: 32, milp_time_limit: 3600}
  geometry: {n_samples: 5000}
resources:                    # per job on a cluster (profiles/slurm); the study and the calibration run one map per
                              # job (n_batches = n_maps), grouped ten to a SLURM job by the profile
  study_batch: {runtime: 20}
  real_study_batch: {runtime: 20}
  calib_batch: {runtime: 20}
  surrogate_data: {mem_mb: 4000, runtime: 240}
  surrogate_train: {mem_mb: 32000, runtime: 720, gpu: 1}   # the paper's network, 30 epochs, on one GPU
  surrogate_study: {runtime: 20}
  analysis: {mem_mb: 16000, runtime: 240}
