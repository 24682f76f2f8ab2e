# The study's DAG. Every parameter comes from params/: plain `snakemake -j2` runs the default
# profile (params/default.yaml); `snakemake -j2 --configfile params/ci.yaml` the CI-sized one.
# Executed notebooks go to results/<profile>/notebooks/, rendered HTML to the profile's
# reports_dir (reports/ for the default profile, committed).

import os

from snakemake.utils import validate

configfile: os.path.join(workflow.basedir, "params", "default.yaml")


def _typed(value, depth=0):
    """--config reads a nested value (city_tiles='{tile_m: 500}') as text: each text inside a
    section becomes the number, boolean or null it spells, as in a YAML profile."""
    import yaml

    if isinstance(value, dict):
        return {k: _typed(v, depth + 1) for k, v in value.items()}
    if isinstance(value, list):
        return [_typed(v, depth + 1) for v in value]
    if isinstance(value, str) and depth > 1:
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError:
            return value
        return parsed if parsed is None or isinstance(parsed, (bool, int, float)) else value
    return value


config.update(_typed(dict(config)))


# the merged profile (default.yaml plus any --configfile / --config) against its schema: a misspelt
# or mistyped key fails here, naming the key, before any rule runs
validate(config, os.path.join(workflow.basedir, "schemas", "config.schema.yaml"))


include: "rules/common.smk"
include: "rules/study.smk"
include: "rules/calibration.smk"
include: "rules/surrogate.smk"
include: "rules/reports.smk"
include: "rules/city.smk"
include: "rules/tiles.smk"

# tiny steps run where snakemake runs, not as cluster jobs
localrules: calibration, plotly_js, city, surrogate_full


rule all:
    default_target: True
    input:
        f"{REPORTS}/index.html",
        expand(f"{REPORTS}/{{name}}.html", name=ANALYSES),
        f"{REPORTS}/figures/city_example.png",
        f"{REPORTS}/{PLOTLY_JS}",
