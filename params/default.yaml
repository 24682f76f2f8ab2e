# The default profile: what plain `snakemake -j2` runs.
profile: default
threads: 2          # per rule; -j2 runs two rules at once, so kernels get `threads` each
map:
  size: 128         # M: cells per side (the paper's 128 x 128 grid)
  crop_px: 256      # source pixels per side (1 m each): 2 m per cell until the calibration decides
  seed: 7
  source: synthetic # or masks:DIR (a folder of Massachusetts-style PNG/TIFF masks)
k: 3
