# Analyses: one papermill notebook each, rendered to HTML; then the claims table.


rule example_map:
    output:
        f"{RES}/maps/example.npy",
    params:
        m=config["map"],
    log:
        f"{RES}/logs/example_map.log",
    shell:
        "repro map --size {params.m[size]} --seed {params.m[seed]} --crop-px {params.m[crop_px]} "
        "--source {params.m[source]} --out {output} > {log} 2>&1"


def analysis_inputs(wildcards):
    extra = {}
    if wildcards.name == "examples":
        extra["examples"] = rules.example_map.output
    if wildcards.name in ("study", "surrogate"):  # the study's tables joined by greedy with each network
        extra["summary"] = study_tables("summary") + surrogate_tables("summary")
        extra["traces"] = study_tables("traces") + surrogate_tables("traces")
        extra["timings"] = study_tables("timings") + surrogate_tables("timings")  # joined by study.load_summary
    if wildcards.name in ("surrogate", "geometry"):
        extra["data"] = expand(f"{RES}/surrogate/data/{{ds}}.done", ds=NETS)
        extra["models"] = surrogate_models()
    if wildcards.name == "surrogate":
        extra["examples"] = rules.example_map.output
    if wildcards.name == "geometry":
        extra["summary"] = surrogate_tables("summary")
    if wildcards.name == "calibration":
        extra["summary"] = calib_tables("summary")
        extra["traces"] = calib_tables("traces")
        extra["timings"] = calib_tables("timings")
    return {"nb": os.path.join(NOTEBOOKS, f"{wildcards.name}.ipynb"), **extra}


def analysis_params(wildcards, input, output):
    extra = {"claims_out": str(output.claims)}
    if wildcards.name == "examples":
        extra["map_path"] = str(input.examples)
    if wildcards.name == "study":
        extra.update(summary_paths=list(input.summary), traces_paths=list(input.traces),
                     **{key: S[key] for key in ("n_maps", "map_size", "crop_px", "map_seed", "max_sensors")})
    if wildcards.name == "surrogate":
        extra.update(summary_paths=list(input.summary), traces_paths=list(input.traces), map_path=str(input.examples),
                     data_dirs={ds: f"{RES}/surrogate/data/{ds}" for ds in NETS},
                     model_paths=dict(zip(NETS, map(str, input.models))), example_eps=N["example_eps"],
                     timing_size=N["map_size"], surrogate=N,
                     **{key: S[key] for key in ("n_maps", "map_size", "crop_px", "map_seed", "max_sensors", "eps")})
    if wildcards.name == "geometry":
        extra.update(summary_paths=list(input.summary), data_dirs={ds: f"{RES}/surrogate/data/{ds}" for ds in NETS},
                     model_paths=dict(zip(NETS, map(str, input.models))), max_sensors=S["max_sensors"])
    if wildcards.name == "calibration":
        extra.update(summary_paths=list(input.summary), traces_paths=list(input.traces),
                     maps_needed=S["n_maps"] + sum(d["n_maps"] for d in N["datasets"].values()),
                     **{key: C[key] for key in ("crops", "n_maps", "map_size", "map_seed", "max_sensors",
                                                 "sensitivity_maps")})
    return nb_params(wildcards.name, **extra)


rule analysis:
    input:
        unpack(analysis_inputs),
    output:
        nb=f"{RES}/notebooks/{{name}}.ipynb",
        claims=f"{RES}/claims/{{name}}.json",
    wildcard_constraints:
        name="|".join(ANALYSES + ["calibration"]),
    params:
        p=analysis_params,
        timeout=config["timeout"],
        env=lambda wildcards, threads: threads_env(threads),
    # the registry's threads: "all" for the reports that time kernels or run them in parallel
    threads: lambda wildcards: config["threads"] if REGISTRY[wildcards.name].threads == "all" else 1
    log:
        f"{RES}/logs/{{name}}.log",
    shell:
        "{params.env} papermill {input.nb} {output.nb} -k python3 --execution-timeout {params.timeout} "
        "{params.p} > {log} 2>&1"


rule render:
    input:
        f"{RES}/notebooks/{{name}}.ipynb",
    output:
        f"{REPORTS}/{{name}}.html",
    wildcard_constraints:
        name="|".join(ANALYSES + ["calibration"]),
    log:
        f"{RES}/logs/render_{{name}}.log",
    shell:
        "jupyter nbconvert --to html --no-input --output-dir {REPORTS} --output {wildcards.name} {input} > {log} 2>&1"


# the calibration's claims (committed with its report) join the table when they exist
CALIB_DONE = [f"{REPORTS}/calibration.json"] if os.path.exists(f"{REPORTS}/calibration.json") else []


rule index:
    input:
        claims=expand(f"{RES}/claims/{{name}}.json", name=ANALYSES) + CALIB_DONE,
        reports=expand(f"{REPORTS}/{{name}}.html", name=ANALYSES)
        + ([f"{REPORTS}/calibration.html"] if CALIB_DONE else []),
    output:
        f"{REPORTS}/index.html",
    params:
        note=f"Profile {PROFILE}: the scale of every number is in its report and in params/{PROFILE}.yaml.",
    log:
        f"{RES}/logs/index.log",
    shell:
        "python -m repro.report index --claims {input.claims} --reports {input.reports} --profile {PROFILE} "
        "--commit {COMMIT} --note {params.note:q} --results-dir {RES} --out {output} > {log} 2>&1"
