# The README's worked example: a real neighbourhood imported, placed on and exported for GIS, with
# its figure. Every command is the documented CLI (repro import | place | coverage).

CITY = config["city"]


rule city_example:
    output:
        heights=f"{RES}/city/example.npy",
        sidecar=f"{RES}/city/example.json",
        result=f"{RES}/city/result.json",
        geojson=f"{RES}/city/sensors.geojson",
        raster=f"{RES}/city/coverage.tif",
        figure=f"{REPORTS}/figures/city_example.png",
    params:
        c=CITY,
        bbox=",".join(str(v) for v in CITY["bbox"]),
        env=lambda wildcards, threads: threads_env(threads),
    threads: 1
    benchmark:
        f"{RES}/benchmarks/city_example.tsv",
    log:
        f"{RES}/logs/city_example.log",
    resources:
        **rule_resources("city_example"),
    shell:
        "mkdir -p $(dirname {output.figure}) && ( {params.env} repro import {params.c[source]} --bbox {params.bbox} "
        "--cell-m {params.c[cell_m]} --out {output.heights} && "
        "{params.env} repro place --heights {output.heights} --k {params.c[k]} --target {params.c[target]} "
        "--mount-m {params.c[mount_m]} --quiet --geojson {output.geojson} --out {output.result} && "
        "{params.env} repro coverage --heights {output.heights} --sensors {output.result} --raster {output.raster} && "
        "{params.env} repro report city-figure --heights {output.heights} --sensors {output.result} "
        "--raster {output.raster} --k {params.c[k]} --out {output.figure} ) > {log} 2>&1"
