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
# the job states come from squeue, not sacct: the executor (2.8.0) reads sacct's state of a cancelled
# job ("CANCELLED by 1234") as still running and waits for it for ever (tests/test_real_slurm.py found
# it); squeue says "CANCELLED". squeue keeps a finished job MinJobAge seconds (300 by default): the
# executor polls every 180 s at most, and falls back to sacct itself where MinJobAge is below 120 s
slurm-status-command: squeue
cores: 16                     # the cores of one node of your partition: a group job (below) runs its jobs side
                              # by side up to this many threads, then one after another, and asks for that
                              # width (more than a node has waits in the queue for ever: PartitionConfig);
                              # also the local rules' cores, and a dry run (-n) caps each job's threads at
                              # it, so 16 shows the paper profile's as they are. One node: --cores $(nproc)
# default-resources:
#   slurm_account: ACCOUNT
#   slurm_partition: PARTITION
# the GPU job (surrogate_train on params/paper.yaml asks for gpu=1) may need a partition of its own:
# set-resources:
#   surrogate_train:
#     slurm_partition: gpu
#     gpu_model: a100
# small per-map jobs go to SLURM ten at a time (one submission: its jobs side by side up to `cores`
# threads, in layers one after another beyond; it asks the layer's memory and the layers' runtimes
# summed), the city's tiles four at a time. A retry asks resources.retry_factor (2) times the memory
# and the time of the attempt before: a job killed for its memory (OverMemoryKill, cgroups) or its
# time limit, or scancelled, comes back once with room (retries: 1)
groups:
  study_batch: per_map
  real_study_batch: per_map
  calib_batch: per_map
  surrogate_study: per_map
  city_tile: city_tiles
group-components:
  per_map: 10
  city_tiles: 4
