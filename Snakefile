# The study's DAG. Every parameter comes from params/: plain `snakemake -j2` runs the default
# profile (params/default.yaml); `snakemake -j2 --configfile params/ci.yaml` the CI-sized one.
# Executed notebooks go to results/<profile>/notebooks/, rendered HTML to the profile's
# reports_dir (reports/ for the default profile, committed).

import os

configfile: os.path.join(workflow.basedir, "params", "default.yaml")


include: "rules/common.smk"
include: "rules/study.smk"
include: "rules/calibration.smk"
include: "rules/surrogate.smk"
include: "rules/reports.smk"


rule all:
    default_target: True
    input:
        f"{REPORTS}/index.html",
        expand(f"{REPORTS}/{{name}}.html", name=ANALYSES),
