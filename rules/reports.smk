# Analyses: one papermill notebook each, rendered to HTML; then the claims table.


rule example_map:
    output:
        f"{RES}/maps/example.npy",
    params:
        m=config["map"],
    benchmark:
        f"{RES}/benchmarks/example_map.tsv",
    log:
        f"{RES}/logs/example_map.log",
    resources:
        **rule_resources("example_map"),
    shell:
        "repro map --size {params.m[size]} --seed {params.m[seed]} --crop-px {params.m[crop_px]} "
        "--source {params.m[source]} --out {output} > {log} 2>&1"


# The files of each input group of the registry (repro.analyses.INPUT_GROUPS) and the notebook
# parameters they set: an analysis's rule takes its inputs and parameters from its registry entry.
def group_files(group):
    if group == "example_map":
        return {"example": rules.example_map.output[0]}
    if group == "study_tables":  # the study's tables joined by greedy with each network; real footprints apart
        return {**{kind: study_tables(kind) + surrogate_tables(kind) for kind in ("summary", "traces", "timings")},
                **{f"real_{kind}": real_study_tables(kind) for kind in ("summary", "traces", "timings")}}
    if group == "surrogate_tables":
        return {"summary": surrogate_tables("summary")}
    if group == "surrogate_data":
        return {"data": expand(f"{RES}/surrogate/data/{{ds}}.done", ds=NETS)}
    if group == "surrogate_models":
        return {"models": surrogate_models()}
    if group == "calibration_tables":
        return {kind: calib_tables(kind) for kind in ("summary", "traces", "timings")}
    raise ValueError(f"unknown input group {group!r}")


def group_params(group, input):
    if group == "example_map":
        return {"map_path": str(input.example)}
    if group == "study_tables":
        return {"summary_paths": list(input.summary), "traces_paths": list(input.traces),
                "real_summary_paths": list(input.real_summary), "real_traces_paths": list(input.real_traces)}
    if group == "calibration_tables":
        return {"summary_paths": list(input.summary), "traces_paths": list(input.traces)}
    if group == "surrogate_tables":
        return {"summary_paths": list(input.summary)}
    if group == "surrogate_data":
        return {"data_dirs": {ds: f"{RES}/surrogate/data/{ds}" for ds in NETS}}
    if group == "surrogate_models":
        return {"model_paths": dict(zip(NETS, map(str, input.models)))}
    raise ValueError(f"unknown input group {group!r}")


DERIVED_VALUES = {
    "maps_needed": lambda: S["n_maps"] + sum(d["n_maps"] for d in N["datasets"].values()),
}


def config_value(key):
    """A registry config reference: ``section.key``, ``section``, or ``=derived``."""
    if key.startswith("="):
        return DERIVED_VALUES[key[1:]]()
    value = config
    for part in key.split("."):
        value = value[part]
    return value


def analysis_inputs(wildcards):
    files = {}
    for group in REGISTRY[wildcards.name].inputs:
        files.update(group_files(group))
    return {"nb": os.path.join(NOTEBOOKS, f"{wildcards.name}.ipynb"), **files}


def analysis_params(wildcards, input, output):
    spec = REGISTRY[wildcards.name]
    extra = {"claims_out": str(output.claims)}
    for group in spec.inputs:
        extra.update(group_params(group, input))
    extra.update({param: config_value(key) for param, key in spec.config.items()})
    return nb_params(wildcards.name, **extra)


rule analysis:
    input:
        unpack(analysis_inputs),
    output:
        nb=f"{RES}/notebooks/{{name}}.ipynb",
        claims=f"{RES}/claims/{{name}}.json",
    wildcard_constraints:
        name="|".join(REGISTRY),
    params:
        p=analysis_params,
        timeout=config["timeout"],
        env=lambda wildcards, threads: threads_env(threads),
    # the registry's threads: "all" for the reports that time kernels or run them in parallel
    threads: lambda wildcards: config["threads"] if REGISTRY[wildcards.name].threads == "all" else 1
    benchmark:
        f"{RES}/benchmarks/{{name}}.tsv",
    log:
        f"{RES}/logs/{{name}}.log",
    resources:
        **rule_resources("analysis"),
    shell:
        "{params.env} papermill {input.nb} {output.nb} -k python3 --execution-timeout {params.timeout} "
        "{params.p} > {log} 2>&1"


rule render:
    input:
        f"{RES}/notebooks/{{name}}.ipynb",
    output:
        f"{REPORTS}/{{name}}.html",
    wildcard_constraints:
        name="|".join(REGISTRY),
    params:
        templates=os.path.join(workflow.basedir, "templates"),  # templates/offline: nothing from a CDN
    benchmark:
        f"{RES}/benchmarks/render_{{name}}.tsv",
    log:
        f"{RES}/logs/render_{{name}}.log",
    resources:
        **rule_resources("render"),
    shell:
        "jupyter nbconvert --to html --no-input --TemplateExporter.extra_template_basedirs={params.templates} "
        "--template offline --output-dir {REPORTS} --output {wildcards.name} {input} > {log} 2>&1"


rule plotly_js:
    output:
        f"{REPORTS}/{PLOTLY_JS}",
    benchmark:
        f"{RES}/benchmarks/plotly_js.tsv",
    log:
        f"{RES}/logs/plotly_js.log",
    resources:
        **rule_resources("plotly_js"),
    shell:
        "repro report plotly-js --out {output} > {log} 2>&1"


def optional_state(path):
    import hashlib

    try:
        return hashlib.sha256(open(path, "rb").read()).hexdigest()[:16]
    except OSError:
        return "absent"


rule index:
    input:
        claims=expand(f"{RES}/claims/{{name}}.json", name=ANALYSES),
        reports=expand(f"{REPORTS}/{{name}}.html", name=ANALYSES),
    output:
        f"{REPORTS}/index.html",
    params:
        note=f"Profile {PROFILE}: the scale of every number is in its report and in params/{PROFILE}.yaml.",
        # the calibration has a target of its own (snakemake calibration): its committed claims file joins
        # the table when it is there, read when the index runs, with its own stamp (no parse-time input)
        optional=f"{REPORTS}/calibration.json",
        # what the optional file holds, read when the DAG is built (not when the Snakefile is parsed): a
        # change of it (the calibration run, or removed) is a change of params, and the index reruns
        optional_state=lambda wildcards: optional_state(f"{REPORTS}/calibration.json"),
    benchmark:
        f"{RES}/benchmarks/index.tsv",
    log:
        f"{RES}/logs/index.log",
    resources:
        **rule_resources("index"),
    shell:
        "repro report index --claims {input.claims} --reports {input.reports} --profile {PROFILE} "
        "--optional-claims {params.optional} --commit {COMMIT} --note {params.note:q} --results-dir {RES} "
        "--out {output} > {log} 2>&1"
