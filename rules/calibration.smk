# The map-scale calibration: `snakemake -j2 calibration` (not part of `all`). Its report and its
# claims file are written into the profile's reports_dir; the claims table picks them up.

C = config["calibration"]
CALIB_BATCHES = list(range(C["n_batches"]))
# the synthetic source always; a masks folder too when calibration.masks names one
CALIB_SOURCES = {"synthetic": "synthetic", **({"masks": f"masks:{C['masks']}"} if C.get("masks") else {})}


rule calib_batch:
    output:
        summary=f"{RES}/calibration/{{src}}/crop{{crop}}/summary_{{batch}}.parquet",
        traces=f"{RES}/calibration/{{src}}/crop{{crop}}/traces_{{batch}}.parquet",
        timings=f"{RES}/calibration/{{src}}/crop{{crop}}/timings_{{batch}}.parquet",  # beside the summary
    wildcard_constraints:
        src="synthetic|masks",
        crop=r"\d+",
        batch=r"\d+",
    params:
        c=C,
        methods=",".join(C["methods"]),
        source=lambda wildcards: CALIB_SOURCES[wildcards.src],
        env=lambda wildcards, threads: threads_env(threads),
    threads: 1
    log:
        f"{RES}/logs/calib_{{src}}_{{crop}}_{{batch}}.log",
    shell:
        "{params.env} python -m repro.study batch --batch {wildcards.batch} --n-batches {params.c[n_batches]} "
        "--n-maps {params.c[n_maps]} --map-seed {params.c[map_seed]} --size {params.c[map_size]} "
        "--crop-px {wildcards.crop} --source {params.source} --methods {params.methods} --where street "
        "--k {params.c[k]} --eps {params.c[eps]} --max-sensors {params.c[max_sensors]} "
        "--summary {output.summary} --traces {output.traces} > {log} 2>&1"


def calib_tables(kind):
    return expand(f"{RES}/calibration/{{src}}/crop{{crop}}/{kind}_{{batch}}.parquet", src=list(CALIB_SOURCES),
                  crop=C["crops"], batch=CALIB_BATCHES)


rule calibration:
    input:
        html=f"{REPORTS}/calibration.html",
        claims=f"{RES}/claims/calibration.json",
    output:
        f"{REPORTS}/calibration.json",
    shell:
        "cp {input.claims} {output}"
