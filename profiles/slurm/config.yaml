# Snakemake profile for a SLURM cluster (snakemake-executor-plugin-slurm 2.8, in environment.txt):
#
#   snakemake --profile profiles/slurm --configfile params/paper.yaml          # the paper's scale
#   snakemake --profile profiles/slurm city --config city_tiles='{heights: city.npy}'   # a city in tiles
#
# Every rule's threads (cpus-per-task), mem_mb and runtime (minutes), and the GPU of training, come
# from the params profile's `resources:` section (params/default.yaml, scaled in params/paper.yaml),
# so one place sizes the jobs for a local run and a cluster alike. The account and the partition are
# your cluster's: pass them as below, or uncomment the two lines.
#
#   snakemake --profile profiles/slurm --configfile params/paper.yaml \
#       --default-resources slurm_account=ACCOUNT slurm_partition=PARTITION
executor: slurm
jobs: 100                     # at most this many SLURM jobs queued or running at once
latency-wait: 60              # a shared file system can show a job's outputs late
rerun-incomplete: true        # a job killed with its node reruns; every step resumes (see the README)
retries: 1                    # once more on a failure (a lost node), not forever
printshellcmds: true
cores: 16                     # for the local rules only (cluster jobs get their own threads); a dry run (-n)
                              # caps each job's threads at it too, so 16 shows the paper profile's as they are
# default-resources:
#   slurm_account: ACCOUNT
#   slurm_partition: PARTITION
# the GPU job (surrogate_train on params/paper.yaml asks for gpu=1) may need a partition of its own:
# set-resources:
#   surrogate_train:
#     slurm_partition: gpu
#     gpu_model: a100
# small per-map jobs go to SLURM ten at a time (one submission, run one after the other on the
# cores it asks for), the city's tiles four at a time
groups:
  study_batch: per_map
  real_study_batch: per_map
  calib_batch: per_map
  surrogate_study: per_map
  city_tile: city_tiles
group-components:
  per_map: 10
  city_tiles: 4
