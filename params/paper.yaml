# The paper's full scale: for a bigger machine or a cluster (Snakemake's SLURM executor).
profile: paper
threads: 8
map:
  size: 128
  crop_px: 256
  seed: 7
  source: synthetic
k: 3
