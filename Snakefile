# The study's DAG. Every parameter comes from params/ (default profile: params/default.yaml;
# another: `snakemake -j2 --configfile params/ci.yaml`). So far: the engine's smoke target, one
# sampled map and what its street sensors can see at best (the ceiling).

configfile: "params/default.yaml"

PROFILE = config["profile"]
RES = f"results/{PROFILE}"


rule all:
    input:
        f"{RES}/engine/ceiling.json",


rule sample_map:
    output:
        f"{RES}/engine/map.npy",
    params:
        m=config["map"],
    threads: 1
    log:
        f"{RES}/logs/sample_map.log",
    shell:
        "repro map --size {params.m[size]} --seed {params.m[seed]} --crop-px {params.m[crop_px]} "
        "--source {params.m[source]} --out {output} > {log} 2>&1"


rule ceiling:
    input:
        rules.sample_map.output,
    output:
        f"{RES}/engine/ceiling.json",
    params:
        k=config["k"],
    threads: config["threads"]
    log:
        f"{RES}/logs/ceiling.log",
    shell:
        "NUMBA_NUM_THREADS={threads} OMP_NUM_THREADS={threads} "
        "repro coverage --heights {input} --k {params.k} > {output}.tmp 2> {log} && mv {output}.tmp {output}"
