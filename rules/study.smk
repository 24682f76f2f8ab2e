# The performance study: every method on the same maps, in batches so -j2 runs two side by side.

S = config["study"]
STUDY_BATCHES = list(range(S["n_batches"]))


rule study_batch:
    output:
        summary=f"{RES}/study/{{where}}/summary_{{batch}}.parquet",
        traces=f"{RES}/study/{{where}}/traces_{{batch}}.parquet",
        timings=f"{RES}/study/{{where}}/timings_{{batch}}.parquet",  # written beside the summary
    wildcard_constraints:
        where="street|anywhere",
        batch=r"\d+",
    params:
        s=S,
        methods=",".join(S["methods"]),
        spread=",".join(S["spread_methods"]),
        spread_seeds=",".join(str(v) for v in S["spread_seeds"]),
        env=lambda wildcards, threads: threads_env(threads),
    threads: 1
    benchmark:
        f"{RES}/benchmarks/study_{{where}}_{{batch}}.tsv",
    log:
        f"{RES}/logs/study_{{where}}_{{batch}}.log",
    resources:
        **rule_resources("study_batch"),
    shell:
        "{params.env} repro study batch --batch {wildcards.batch} --n-batches {params.s[n_batches]} "
        "--n-maps {params.s[n_maps]} --map-seed {params.s[map_seed]} --size {params.s[map_size]} "
        "--crop-px {params.s[crop_px]} --source {params.s[source]} --methods {params.methods} "
        "--spread-methods {params.spread} --spread-seeds {params.spread_seeds} --where {wildcards.where} "
        "--k {params.s[k]} --eps {params.s[eps]} --max-sensors {params.s[max_sensors]} "
        "--summary {output.summary} --traces {output.traces} > {log} 2>&1"


def study_tables(kind):
    return expand(f"{RES}/study/{{where}}/{kind}_{{batch}}.parquet", where=S["where"], batch=STUDY_BATCHES)


# The same exact methods on real footprints: map i is the i-th non-overlapping square of the
# source (repro.maps.environments.grid_crops), at the study's map size and scale.
R = S.get("real")
REAL_BATCHES = list(range(R["n_batches"])) if R else []


rule real_study_batch:
    output:
        summary=f"{RES}/study_real/{{where}}/summary_{{batch}}.parquet",
        traces=f"{RES}/study_real/{{where}}/traces_{{batch}}.parquet",
        timings=f"{RES}/study_real/{{where}}/timings_{{batch}}.parquet",  # written beside the summary
    wildcard_constraints:
        where="street|anywhere",
        batch=r"\d+",
    params:
        s=S,
        r=R,
        select=R.get("select", "all") if R else "all",
        methods=",".join(S["methods"]),
        env=lambda wildcards, threads: threads_env(threads),
    threads: 1
    benchmark:
        f"{RES}/benchmarks/real_study_{{where}}_{{batch}}.tsv",
    log:
        f"{RES}/logs/real_study_{{where}}_{{batch}}.log",
    resources:
        **rule_resources("real_study_batch"),
    shell:
        "{params.env} repro study batch --batch {wildcards.batch} --n-batches {params.r[n_batches]} "
        "--n-maps {params.r[n_maps]} --map-seed {params.r[map_seed]} --size {params.s[map_size]} "
        "--crop-px {params.s[crop_px]} --source {params.r[source]:q} --crops grid --select {params.select} "
        "--methods {params.methods} "
        "--where {wildcards.where} --k {params.s[k]} --eps {params.s[eps]} --max-sensors {params.s[max_sensors]} "
        "--summary {output.summary} --traces {output.traces} > {log} 2>&1"


def real_study_tables(kind):
    return expand(f"{RES}/study_real/{{where}}/{kind}_{{batch}}.parquet", where=S["where"], batch=REAL_BATCHES)
