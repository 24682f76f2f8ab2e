# The study's DAG. Every parameter comes from params/: plain `snakemake -j2` runs the default
# profile (params/default.yaml); `snakemake -j2 --configfile params/ci.yaml` the CI-sized one.
# Executed notebooks go to results/<profile>/notebooks/, rendered HTML to the profile's
# reports_dir (reports/ for the default profile, committed).

import os

from snakemake.utils import validate

configfile: os.path.join(workflow.basedir, "params", "default.yaml")


# the merged profile (default.yaml plus any --configfile / --config) against its schema: a misspelt
# or mistyped key fails here, naming the key, before any rule runs
validate(config, os.path.join(workflow.basedir, "schemas", "config.schema.yaml"))


include: "rules/common.smk"
include: "rules/study.smk"
include: "rules/calibration.smk"
include: "rules/surrogate.smk"
include: "rules/reports.smk"
include: "rules/city.smk"


rule all:
    default_target: True
    input:
        f"{REPORTS}/index.html",
        expand(f"{REPORTS}/{{name}}.html", name=ANALYSES),
        f"{REPORTS}/figures/city_example.png",
        f"{REPORTS}/{PLOTLY_JS}",
