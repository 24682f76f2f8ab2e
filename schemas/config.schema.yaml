# JSON schema of the params profiles (params/default.yaml, merged with --configfile overrides such as
# params/ci.yaml and params/paper.yaml). The Snakefile validates the merged config before any rule
# runs: a misspelt key or a value of the wrong type fails at parse time, naming the key.
$schema: "https://json-schema.org/draft/2020-12/schema"
description: the study's parameters (one profile)
type: object
additionalProperties: false
definitions:
  count: {type: integer, minimum: 1}
  seed: {type: integer, minimum: 0}
  fraction: {type: number, exclusiveMinimum: 0, maximum: 1}
  eps: {type: number, minimum: 0, exclusiveMaximum: 1}
  source: {type: string, pattern: "^(synthetic|masks:.+|osm:.+)$", description: "synthetic, masks:DIR or osm:SPEC (real footprints, e.g. osm:helsinki,kotka)"}
  method: {type: string, enum: [greedy, lazy, stochastic, parallel, random]}
  job:
    type: object
    additionalProperties: false
    properties:
      mem_mb: {type: integer, minimum: 1, description: "memory, MB"}
      runtime: {type: integer, minimum: 1, description: "wall time, minutes"}
      gpu: {type: integer, minimum: 0, description: "GPUs"}
  dataset:
    type: object
    additionalProperties: false
    required: [eps, n_maps, map_seed]
    properties:
      eps: {type: number, minimum: 0, exclusiveMaximum: 1}
      n_maps: {type: integer, minimum: 2}
      map_seed: {$ref: "#/definitions/seed"}
required: [profile, reports_dir, timeout, threads, cpu_isa, map_scale_m, map, city, city_tiles, study, calibration, surrogate, notebooks,
           resources, plan]
properties:
  plan:
    type: object
    additionalProperties: false
    description: the analysis plan's numbers (docs/analysis-plan.md, repro.analyses.plan.PLAN_KEYS); fixed before the data
    required: [alpha, equivalence_ratio, chance_factor, min_untied, stall_margin, majority, under_limit, timing_factor, spacing_ratio]
    properties:
      alpha: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
      equivalence_ratio: {type: number, exclusiveMinimum: 1}
      chance_factor: {type: number, minimum: 1}
      min_untied: {type: integer, minimum: 1}
      stall_margin: {type: number, minimum: 0, maximum: 1}
      majority: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
      under_limit: {type: integer, minimum: 1}
      timing_factor: {type: number, exclusiveMinimum: 0}
      spacing_ratio: {type: number, exclusiveMinimum: 0}
  profile: {type: string, pattern: "^[A-Za-z0-9_-]+$", description: "name; results go to results/<profile>"}
  reports_dir: {type: string, description: "where rendered reports go"}
  timeout: {type: integer, minimum: 1, description: "papermill --execution-timeout per cell, seconds"}
  threads: {$ref: "#/definitions/count", description: "threads of the heavy rules"}
  cpu_isa: {type: string, enum: [default, avx2, avx512, native], description: "the instruction set torch's kernels dispatch to (repro.base.isa)"}
  map_scale_m: {type: number, exclusiveMinimum: 0, description: "metres per cell of every sampled map (the crop is
    map_size * map_scale_m source pixels of 1 m, a whole number): set here only, the workflow derives each section's crop_px"}
  map:
    type: object
    additionalProperties: false
    required: [size, seed, source]
    properties:
      size: {$ref: "#/definitions/count"}
      seed: {$ref: "#/definitions/seed"}
      source: {$ref: "#/definitions/source"}
  city:
    type: object
    additionalProperties: false
    required: [source, bbox, cell_m, k, target, mount_m]
    properties:
      source: {type: string}
      bbox: {type: array, items: {type: number}, minItems: 4, maxItems: 4}
      cell_m: {type: number, exclusiveMinimum: 0}
      k: {$ref: "#/definitions/count"}
      target: {type: number, exclusiveMinimum: 0, maximum: 1}
      mount_m: {type: number, minimum: 0}
  city_tiles:
    type: object
    additionalProperties: false
    required: [heights, source, cell_m, name, tile_m, max_range_m, mount_m, k, target, target_of, tile_target, eps, seed,
               max_memory_gib, merge_memory_gib, coverage_raster]
    properties:
      heights: {type: ["string", "null"], description: "a map bundle's heights .npy (repro import); null: import source"}
      source: {type: string, description: "what repro import reads when heights is null"}
      cell_m: {type: number, exclusiveMinimum: 0}
      name: {type: ["string", "null"], pattern: "^[A-Za-z0-9_.-]+$"}
      tile_m: {type: number, exclusiveMinimum: 0}
      max_range_m: {type: number, exclusiveMinimum: 0}
      mount_m: {type: number, minimum: 0}
      k: {$ref: "#/definitions/count"}
      target: {$ref: "#/definitions/fraction"}
      target_of: {type: string, enum: [ceiling, free]}
      tile_target: {oneOf: [{type: "null"}, {$ref: "#/definitions/fraction"}]}
      eps: {$ref: "#/definitions/eps"}
      seed: {$ref: "#/definitions/seed"}
      max_memory_gib: {type: number, minimum: 0}
      merge_memory_gib: {type: number, minimum: 0}
      coverage_raster: {type: boolean}
  resources:
    type: object
    additionalProperties: false
    required: [default, retry_factor]
    description: "per rule: what its job asks a cluster for"
    properties:
      default: {$ref: "#/definitions/job", required: [mem_mb, runtime, gpu]}
      retry_factor: {type: number, minimum: 1, description: "a retry asks this many times the memory and the runtime of the attempt before"}
    patternProperties:
      "^(calibration|study_batch|real_study_batch|calib_batch|surrogate_data|surrogate_train|surrogate_study|analysis|city_example|city_tile|city_merge|city_coverage|city_import|city_plan|surrogate_plus|example_map|render|plotly_js|index)$":
        {$ref: "#/definitions/job"}
  study:
    type: object
    additionalProperties: false
    required: [n_maps, map_size, map_seed, source, methods, spread_methods, spread_seeds, where, n_batches,
               k, eps, max_sensors]
    properties:
      n_maps: {$ref: "#/definitions/count"}
      map_size: {$ref: "#/definitions/count"}
      map_seed: {$ref: "#/definitions/seed"}
      source: {$ref: "#/definitions/source"}
      methods: {type: array, minItems: 1, items: {$ref: "#/definitions/method"}}
      spread_methods: {type: array, items: {$ref: "#/definitions/method"}}
      spread_seeds: {type: array, items: {$ref: "#/definitions/seed"}}
      where: {type: array, minItems: 1, items: {type: string, enum: [street, anywhere]}}
      n_batches: {$ref: "#/definitions/count"}
      k: {$ref: "#/definitions/count"}
      eps: {$ref: "#/definitions/eps"}
      max_sensors: {$ref: "#/definitions/count"}
      real:
        description: "the same exact methods on non-overlapping squares of real footprints (null: off)"
        oneOf:
          - type: "null"
          - type: object
            additionalProperties: false
            required: [source, n_maps, map_seed, n_batches]
            properties:
              source: {type: string, pattern: "^(osm|masks):.+", description: "an osm:SPEC or masks:DIR source"}
              n_maps: {$ref: "#/definitions/count"}
              map_seed: {$ref: "#/definitions/seed"}
              n_batches: {$ref: "#/definitions/count"}
              select: {type: string, enum: [all, paper], default: all,
                       description: "which squares: all (the first n_maps of the seeded order) or paper (those whose building statistics are the paper's maps', repro.maps.selection)"}
  calibration:
    type: object
    additionalProperties: false
    required: [crops, n_maps, map_size, map_seed, masks, methods, n_batches, k, eps, max_sensors, sensitivity_maps]
    properties:
      crops: {type: array, minItems: 1, items: {$ref: "#/definitions/count"}}
      n_maps: {$ref: "#/definitions/count"}
      map_size: {$ref: "#/definitions/count"}
      map_seed: {$ref: "#/definitions/seed"}
      masks: {type: ["string", "null"]}
      real: {type: ["string", "null"], pattern: "^osm:.+$", description: "real footprints (osm:SPEC) calibrated beside the synthetic maps at the crops that fit; null: none"}
      real_n_maps: {type: ["integer", "null"], minimum: 2, description: "maps per scale of the real source (null: n_maps)"}
      methods: {type: array, minItems: 1, items: {$ref: "#/definitions/method"}}
      n_batches: {$ref: "#/definitions/count"}
      k: {$ref: "#/definitions/count"}
      eps: {$ref: "#/definitions/eps"}
      max_sensors: {$ref: "#/definitions/count"}
      sensitivity_maps: {$ref: "#/definitions/count"}
  surrogate:
    type: object
    additionalProperties: false
    required: [map_size, source, target, max_sensors, val_fraction, split_seed, datasets, plus_seed, train,
               full, study_batches, example_eps, torch_threads, infer_threads]
    properties:
      map_size: {$ref: "#/definitions/count"}
      source: {$ref: "#/definitions/source"}
      target: {$ref: "#/definitions/fraction"}
      max_sensors: {$ref: "#/definitions/count"}
      val_fraction: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1}
      split_seed: {$ref: "#/definitions/seed"}
      torch_threads: {$ref: "#/definitions/count", description: "torch threads of training, the training rule's threads, whatever -j gives it (the networks' bits depend on it)"}
      infer_threads: {$ref: "#/definitions/count", description: "torch threads of every other rule that runs a network (at most its threads)"}
      datasets:
        type: object
        additionalProperties: false
        required: [d0, deps]
        properties:
          d0: {$ref: "#/definitions/dataset"}
          deps: {$ref: "#/definitions/dataset"}
      plus_seed: {$ref: "#/definitions/seed"}
      full:
        type: object
        additionalProperties: false
        description: the heavier target surrogate_full (early stopping on the held-out hit rate; not part of all)
        required: [model, max_train, max_epochs, patience, torch_threads, runtime, gpu]
        properties:
          model:
            oneOf:
              - {type: string, enum: [paper, reduced]}
              - type: object
                additionalProperties: false
                properties:
                  in_channels: {$ref: "#/definitions/count"}
                  n_classes: {$ref: "#/definitions/count"}
                  down_blocks: {type: array, items: {$ref: "#/definitions/count"}}
                  up_blocks: {type: array, items: {$ref: "#/definitions/count"}}
                  bottleneck_layers: {$ref: "#/definitions/count"}
                  growth_rate: {$ref: "#/definitions/count"}
                  out_chans_first_conv: {$ref: "#/definitions/count"}
                  dropout: {type: number, minimum: 0, exclusiveMaximum: 1}
          max_train: {oneOf: [{type: "null"}, {type: integer, minimum: 2}], description: "training samples per network; null: all"}
          max_epochs: {$ref: "#/definitions/count"}
          patience: {$ref: "#/definitions/count", description: "epochs without a better held-out hit rate before it stops"}
          torch_threads: {$ref: "#/definitions/count"}
          runtime: {$ref: "#/definitions/count", description: "minutes a cluster job asks for"}
          gpu: {type: integer, minimum: 0}
      train:
        type: object
        additionalProperties: false
        required: [model, epochs, batch_size, lr, seed, val_eps, norm, max_train, channels_last, bf16]
        properties:
          model:
            oneOf:
              - {type: string, enum: [paper, reduced]}
              - type: object
                additionalProperties: false
                properties:
                  in_channels: {$ref: "#/definitions/count"}
                  n_classes: {$ref: "#/definitions/count"}
                  down_blocks: {type: array, items: {$ref: "#/definitions/count"}}
                  up_blocks: {type: array, items: {$ref: "#/definitions/count"}}
                  bottleneck_layers: {$ref: "#/definitions/count"}
                  growth_rate: {$ref: "#/definitions/count"}
                  out_chans_first_conv: {$ref: "#/definitions/count"}
                  dropout: {type: number, minimum: 0, exclusiveMaximum: 1}
          epochs: {$ref: "#/definitions/count"}
          batch_size: {type: integer, minimum: 2}
          lr: {type: number, exclusiveMinimum: 0}
          seed: {$ref: "#/definitions/seed"}
          val_eps: {$ref: "#/definitions/eps"}
          norm: {type: string, enum: [sample, global]}
          max_train: {type: ["integer", "null"], minimum: 2}
          channels_last: {type: boolean}
          bf16: {type: boolean}
      study_batches: {$ref: "#/definitions/count"}
      example_eps: {$ref: "#/definitions/eps"}
  notebooks:
    type: object
    additionalProperties: false
    properties:
      visibility:
        type: object
        additionalProperties: false
        properties:
          size_2d: {$ref: "#/definitions/count"}
          seed: {$ref: "#/definitions/seed"}
          map_size: {$ref: "#/definitions/count"}
          n_maps: {$ref: "#/definitions/count"}
          sensors_per_map: {$ref: "#/definitions/count"}
      bounds:
        type: object
        additionalProperties: false
        properties:
          map_size: {$ref: "#/definitions/count"}
          seed: {$ref: "#/definitions/seed"}
          k: {$ref: "#/definitions/count"}
          trials: {$ref: "#/definitions/count"}
          n_candidates: {$ref: "#/definitions/count"}
          l_max: {$ref: "#/definitions/count"}
          n_max: {$ref: "#/definitions/count"}
          eps_values: {type: array, minItems: 1, items: {$ref: "#/definitions/eps"}}
          min_candidates: {$ref: "#/definitions/count"}
          min_target: {$ref: "#/definitions/fraction"}
          milp_time_limit: {type: number, exclusiveMinimum: 0}
      examples:
        type: object
        additionalProperties: false
        properties:
          k: {$ref: "#/definitions/count"}
          eps: {$ref: "#/definitions/eps"}
          target: {$ref: "#/definitions/fraction"}
          max_sensors: {$ref: "#/definitions/count"}
          place_seed: {$ref: "#/definitions/seed"}
          spacing_maps: {$ref: "#/definitions/count"}
          spacing_sensors: {type: integer, minimum: 2}
      study:
        type: object
        additionalProperties: false
        properties:
          alpha: {$ref: "#/definitions/fraction"}
      calibration:
        type: object
        additionalProperties: false
        properties:
          alpha: {$ref: "#/definitions/fraction"}
          rel_tol: {type: number, exclusiveMinimum: 0, description: "synthetic matches real on a statistic within this relative difference"}
          ks_tol: {$ref: "#/definitions/fraction", description: "... and within this Kolmogorov-Smirnov distance on a distribution"}
      geometry:
        type: object
        additionalProperties: false
        properties:
          n_samples: {$ref: "#/definitions/count"}
          n_boot: {$ref: "#/definitions/count"}
          seed: {$ref: "#/definitions/seed"}
          labels_view: {type: boolean}
      surrogate:
        type: object
        additionalProperties: false
        properties:
          timing_repeats: {$ref: "#/definitions/count"}
          seed: {$ref: "#/definitions/seed"}
