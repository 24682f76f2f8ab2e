# The map-scale calibration: `snakemake -j2 calibration` (not part of `all`). Its report and its
# claims file are written into the profile's reports_dir; the claims table picks them up.

C = config["calibration"]
CALIB_BATCHES = list(range(C["n_batches"]))
# the synthetic source always; a masks folder too when calibration.masks names one, and real
# footprints (calibration.real, an osm:SPEC source) at the crops that fit every one of its extracts
CALIB_SOURCES = {"synthetic": "synthetic", **({"masks": f"masks:{C['masks']}"} if C.get("masks") else {}),
                 **({"real": C["real"]} if C.get("real") else {})}
CALIB_MAPS = {src: (C.get("real_n_maps") or C["n_maps"]) if src == "real" else C["n_maps"] for src in CALIB_SOURCES}
_CALIB_CROPS = {}


def calib_crops(src):
    """The crops a source runs at: all of calibration.crops, for real footprints those that fit
    (found when the calibration is asked for: the extracts are rasterized then, once)."""
    if src != "real":
        return list(C["crops"])
    if src not in _CALIB_CROPS:
        from repro.maps.environments import source_masks_fit

        _CALIB_CROPS[src] = [c for c in C["crops"] if source_masks_fit(CALIB_SOURCES[src], c)[0]]
    return _CALIB_CROPS[src]


rule calib_batch:
    output:
        summary=f"{RES}/calibration/{{src}}/crop{{crop}}/summary_{{batch}}.parquet",
        traces=f"{RES}/calibration/{{src}}/crop{{crop}}/traces_{{batch}}.parquet",
        timings=f"{RES}/calibration/{{src}}/crop{{crop}}/timings_{{batch}}.parquet",  # beside the summary
    wildcard_constraints:
        src="synthetic|masks|real",
        crop=r"\d+",
        batch=r"\d+",
    params:
        c=C,
        methods=",".join(C["methods"]),
        source=lambda wildcards: CALIB_SOURCES[wildcards.src],
        n_maps=lambda wildcards: CALIB_MAPS[wildcards.src],
        env=lambda wildcards, threads: threads_env(threads),
    threads: 1
    benchmark:
        f"{RES}/benchmarks/calib_{{src}}_{{crop}}_{{batch}}.tsv",
    log:
        f"{RES}/logs/calib_{{src}}_{{crop}}_{{batch}}.log",
    resources:
        **rule_resources("calib_batch"),
    shell:
        "{params.env} repro study batch --batch {wildcards.batch} --n-batches {params.c[n_batches]} "
        "--n-maps {params.n_maps} --map-seed {params.c[map_seed]} --size {params.c[map_size]} "
        "--crop-px {wildcards.crop} --source {params.source:q} --methods {params.methods} --where street "
        "--k {params.c[k]} --eps {params.c[eps]} --max-sensors {params.c[max_sensors]} "
        "--summary {output.summary} --traces {output.traces} > {log} 2>&1"


def calib_tables(kind):
    return [f"{RES}/calibration/{src}/crop{crop}/{kind}_{batch}.parquet" for src in CALIB_SOURCES
            for crop in calib_crops(src) for batch in CALIB_BATCHES]


rule calibration:
    input:
        html=f"{REPORTS}/calibration.html",
        claims=f"{RES}/claims/calibration.json",
    output:
        claims=f"{REPORTS}/calibration.json",
        stamp=f"{REPORTS}/calibration.stamp.json",  # the commit and date the report was made at
    resources:
        **rule_resources("calibration"),
    shell:
        "cp {input.claims} {output.claims} && cp {RES}/claims/calibration.stamp.json {output.stamp}"
