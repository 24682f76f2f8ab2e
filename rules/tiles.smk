# `snakemake -j2 city`: a whole city in tiles (repro.city.tiles). A map bundle (city_tiles.heights, or
# city_tiles.source imported at cell_m) is cut into tiles with a halo of the sensors' range; each
# tile is placed as its own job (round 1), then lazy greedy over the union of the tiles' sensors on
# the whole map (round 2, GreeDi) gives the sensors, exported for GIS, and their coverage raster.
# Other maps: snakemake -j2 city --config city_tiles='{heights: my.npy, max_range_m: 150}'.

T = config["city_tiles"]


def _tiles_name():
    """city_tiles.name, else the heights' or the source's file name without its extension."""
    if T.get("name"):
        return T["name"]
    stem = os.path.splitext(os.path.basename(T["heights"] or T["source"].split(":")[-1]))[0]
    return "".join(ch if ch.isalnum() or ch in "_.-" else "_" for ch in stem)


TILED = f"{RES}/city_tiles/{_tiles_name()}"
TILES_MAP = T["heights"] or f"{TILED}/map.npy"
# the placement options every tile and the merge share (repro tiles place | merge)
TILE_FLAGS = (f"--k {T['k']} --target {T['target']} --target-of {T['target_of']} --eps {T['eps']} --seed {T['seed']} "
              f"--mount-m {T['mount_m']} --max-range-m {T['max_range_m']}"
              + (f" --tile-target {T['tile_target']}" if T.get("tile_target") else ""))


rule city_import:
    output:
        heights=f"{TILED}/map.npy",
        sidecar=f"{TILED}/map.json",
    params:
        t=T,
    resources:
        **rule_resources("city_import"),
    benchmark:
        f"{RES}/benchmarks/city_tiles_{_tiles_name()}_import.tsv",
    log:
        f"{RES}/logs/city_tiles_{_tiles_name()}_import.log",
    shell:
        "repro import {params.t[source]:q} --cell-m {params.t[cell_m]} --out {output.heights} > {log} 2>&1"


checkpoint city_plan:
    input:
        TILES_MAP,
    output:
        f"{TILED}/plan.json",
    params:
        t=T,
    resources:
        **rule_resources("city_plan"),
    benchmark:
        f"{RES}/benchmarks/city_tiles_{_tiles_name()}_plan.tsv",
    log:
        f"{RES}/logs/city_tiles_{_tiles_name()}_plan.log",
    shell:
        "repro tiles plan --heights {input} --tile-m {params.t[tile_m]} "
        "--max-range-m {params.t[max_range_m]} --out {output} > {log} 2>&1"


rule city_tile:
    input:
        plan=f"{TILED}/plan.json",
        heights=TILES_MAP,
    output:
        f"{TILED}/tiles/{{tile}}.json",
    wildcard_constraints:
        tile=r"\d+",
    params:
        flags=TILE_FLAGS,
        gib=T["max_memory_gib"],
        env=lambda wildcards, threads: threads_env(threads),
    threads: 1
    resources:
        **rule_resources("city_tile"),
    benchmark:
        f"{RES}/benchmarks/city_tiles_{_tiles_name()}_tile_{{tile}}.tsv",
    log:
        f"{RES}/logs/city_tiles_{_tiles_name()}_tile_{{tile}}.log",
    shell:
        "{params.env} repro tiles place --plan {input.plan} --tile {wildcards.tile} --heights {input.heights} "
        "{params.flags} --max-memory-gib {params.gib} --quiet --out {output} > {log} 2>&1"


def city_tile_results(wildcards):
    import json as _json

    with open(checkpoints.city_plan.get().output[0]) as f:
        n = len(_json.load(f)["tiles"])
    return expand(f"{TILED}/tiles/{{tile}}.json", tile=range(n))


rule city_merge:
    input:
        plan=f"{TILED}/plan.json",
        heights=TILES_MAP,
        tiles=city_tile_results,
    output:
        result=f"{TILED}/result.json",
        geojson=f"{TILED}/sensors.geojson",
        gpkg=f"{TILED}/sensors.gpkg",
    params:
        flags=TILE_FLAGS,
        gib=T["merge_memory_gib"],
        env=lambda wildcards, threads: threads_env(threads),
    threads: config["threads"]
    resources:
        **rule_resources("city_merge"),
    benchmark:
        f"{RES}/benchmarks/city_tiles_{_tiles_name()}_merge.tsv",
    log:
        f"{RES}/logs/city_tiles_{_tiles_name()}_merge.log",
    shell:
        "{params.env} repro tiles merge --plan {input.plan} --tiles {input.tiles} --heights {input.heights} "
        "{params.flags} --max-memory-gib {params.gib} --quiet --geojson {output.geojson} --gpkg {output.gpkg} "
        "--out {output.result} > {log} 2>&1"


rule city_coverage:
    input:
        result=f"{TILED}/result.json",
        heights=TILES_MAP,
    output:
        raster=f"{TILED}/coverage.tif",
        summary=f"{TILED}/coverage.json",
    params:
        env=lambda wildcards, threads: threads_env(threads),
    threads: config["threads"]
    resources:
        **rule_resources("city_coverage"),
    benchmark:
        f"{RES}/benchmarks/city_tiles_{_tiles_name()}_coverage.tsv",
    log:
        f"{RES}/logs/city_tiles_{_tiles_name()}_coverage.log",
    shell:
        "{params.env} repro coverage --heights {input.heights} --sensors {input.result} --raster {output.raster} "
        "> {output.summary} 2> {log}"


rule city:
    input:
        f"{TILED}/result.json",
        f"{TILED}/sensors.geojson",
        f"{TILED}/sensors.gpkg",
        *([f"{TILED}/coverage.tif"] if T["coverage_raster"] else []),
