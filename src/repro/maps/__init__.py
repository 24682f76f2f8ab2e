"""Maps: the paper's sampled height maps (synthetic footprints, masks, OSM crops) and their morphology."""
