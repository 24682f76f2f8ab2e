# The learned gain: datasets D_0 and D_eps (Algorithm 1 runs), D_+ (a view on both), one network
# per dataset, and greedy with each network on the study's maps. Each step resumes: a dataset keeps
# its chunks and manifest, a training run its checkpoint (neither is a declared output, so a
# failed job leaves them for the next run).

N = config["surrogate"]
NETS = ["d0", "deps", "dplus"]
SUR_BATCHES = list(range(N["study_batches"]))


rule surrogate_data:
    output:
        f"{RES}/surrogate/data/{{ds}}.done",
    wildcard_constraints:
        ds="d0|deps",
    params:
        n={key: N[key] for key in ("map_size", "crop_px", "source", "val_fraction", "split_seed", "target", "max_sensors")},
        d=lambda wildcards: N["datasets"][wildcards.ds],
        folder=lambda wildcards: f"{RES}/surrogate/data/{wildcards.ds}",
        env=lambda wildcards, threads: threads_env(threads),
    threads: 1
    benchmark:
        f"{RES}/benchmarks/surrogate_data_{{ds}}.tsv",
    log:
        f"{RES}/logs/surrogate_data_{{ds}}.log",
    resources:
        **rule_resources("surrogate_data"),
    shell:
        "{params.env} repro surrogate data --out {params.folder} --name {wildcards.ds} "
        "--eps {params.d[eps]} --n-maps {params.d[n_maps]} --map-seed {params.d[map_seed]} "
        "--size {params.n[map_size]} --crop-px {params.n[crop_px]} --source {params.n[source]} "
        "--val-fraction {params.n[val_fraction]} --split-seed {params.n[split_seed]} --target {params.n[target]} "
        "--max-sensors {params.n[max_sensors]} > {log} 2>&1 && cp {params.folder}/manifest.json {output}"


rule surrogate_plus:
    input:
        d0=f"{RES}/surrogate/data/d0.done",
        deps=f"{RES}/surrogate/data/deps.done",
    output:
        f"{RES}/surrogate/data/dplus.done",
    params:
        seed=N["plus_seed"],
        folder=f"{RES}/surrogate/data",
    benchmark:
        f"{RES}/benchmarks/surrogate_plus.tsv",
    log:
        f"{RES}/logs/surrogate_plus.log",
    resources:
        **rule_resources("surrogate_plus"),
    shell:
        "repro surrogate plus --out {params.folder}/dplus --d0 {params.folder}/d0 --deps {params.folder}/deps "
        "--seed {params.seed} > {log} 2>&1 && cp {params.folder}/dplus/manifest.json {output}"


rule surrogate_train:
    input:
        f"{RES}/surrogate/data/{{ds}}.done",
    output:
        f"{RES}/surrogate/nets/{{ds}}/model.pt",
    wildcard_constraints:
        ds="|".join(NETS),
    params:
        t=N["train"],
        config=shlex.quote(json.dumps(N["train"]["model"]) if isinstance(N["train"]["model"], dict)
                           else N["train"]["model"]),
        max_train=f"--max-train {N['train']['max_train']}" if N["train"].get("max_train") else "",
        flags=(" --channels-last" if N["train"].get("channels_last") else "") + (" --bf16" if N["train"].get("bf16") else ""),
        data=lambda wildcards: f"{RES}/surrogate/data/{wildcards.ds}",
        folder=lambda wildcards: f"{RES}/surrogate/nets/{wildcards.ds}",
        env=lambda wildcards, threads: threads_env(threads, N["torch_threads"]),
    threads: N["torch_threads"]  # torch's own count: the rule never runs more
    benchmark:
        f"{RES}/benchmarks/surrogate_train_{{ds}}.tsv",
    log:
        f"{RES}/logs/surrogate_train_{{ds}}.log",
    resources:
        **rule_resources("surrogate_train"),
    shell:
        "{params.env} repro surrogate train --data {params.data} --out {params.folder} "
        "--config {params.config} --epochs {params.t[epochs]} --batch-size {params.t[batch_size]} --lr {params.t[lr]} "
        "--seed {params.t[seed]} --val-eps {params.t[val_eps]} --norm {params.t[norm]} --restart-if-changed "
        "{params.max_train}{params.flags} "
        "> {log} 2>&1"


# The heavier target (not part of `all`): `snakemake -j2 surrogate_full` trains the three networks on
# all their training samples (surrogate.full.max_train: null) until the held-out hit rate stops
# improving (surrogate.full.patience epochs without a better one, at most surrogate.full.max_epochs),
# keeping the best epoch's weights (repro.learned.train.early_stop); the GPU when there is one
# (no rule pins a device: the trainer takes the GPU of the node it lands on). It resumes from its checkpoint like surrogate_train. Its own folder
# (surrogate/full/): the default run's networks are untouched.
FULL = N["full"]
FULL_TRAIN = {**N["train"], **{key: FULL[key] for key in ("model", "max_train")}}


rule surrogate_full_train:
    input:
        f"{RES}/surrogate/data/{{ds}}.done",
    output:
        f"{RES}/surrogate/full/{{ds}}/model.pt",
    wildcard_constraints:
        ds="|".join(NETS),
    params:
        t=FULL_TRAIN,
        f=FULL,
        config=shlex.quote(json.dumps(FULL_TRAIN["model"]) if isinstance(FULL_TRAIN["model"], dict)
                           else FULL_TRAIN["model"]),
        max_train=f" --max-train {FULL_TRAIN['max_train']}" if FULL_TRAIN.get("max_train") else "",
        flags=(" --channels-last" if FULL_TRAIN.get("channels_last") else "")
              + (" --bf16" if FULL_TRAIN.get("bf16") else ""),
        data=lambda wildcards: f"{RES}/surrogate/data/{wildcards.ds}",
        folder=lambda wildcards: f"{RES}/surrogate/full/{wildcards.ds}",
        env=lambda wildcards, threads: threads_env(threads, FULL["torch_threads"]),
    threads: FULL["torch_threads"]  # torch's own count: the rule never runs more
    benchmark:
        f"{RES}/benchmarks/surrogate_full_train_{{ds}}.tsv",
    log:
        f"{RES}/logs/surrogate_full_train_{{ds}}.log",
    resources:
        **{**rule_resources("surrogate_train"), "gpu": FULL["gpu"],
           "runtime": _scaled(FULL["runtime"], config["resources"]["retry_factor"])},
    shell:
        "{params.env} repro surrogate train --data {params.data} --out {params.folder} "
        "--config {params.config} --epochs {params.f[max_epochs]} --patience {params.f[patience]} "
        "--batch-size {params.t[batch_size]} --lr {params.t[lr]} --seed {params.t[seed]} "
        "--val-eps {params.t[val_eps]} --norm {params.t[norm]} --restart-if-changed"
        "{params.max_train}{params.flags} > {log} 2>&1"


rule surrogate_full:
    input:
        expand(f"{RES}/surrogate/full/{{ds}}/model.pt", ds=NETS),


def full_models():
    """The heavier target's networks (rule surrogate_full_train)."""
    return expand(f"{RES}/surrogate/full/{{ds}}/model.pt", ds=NETS)


def surrogate_models():
    """The networks every consumer uses (the network study's greedy runs, and through the input
    group surrogate_models the surrogate and geometry reports), so that the study's tables and the
    reports' network rows come from the same networks: the heavier target's when all three of its
    models exist when the DAG is built (snakemake -j2 surrogate_full, run before), else the default
    run's (rule surrogate_train)."""
    full = full_models()
    if all(os.path.exists(p) for p in full):
        return full
    return expand(f"{RES}/surrogate/nets/{{ds}}/model.pt", ds=NETS)


rule surrogate_study:
    input:
        models=surrogate_models(),
    output:
        summary=f"{RES}/study/street/surrogate_summary_{{batch}}.parquet",
        traces=f"{RES}/study/street/surrogate_traces_{{batch}}.parquet",
        timings=f"{RES}/study/street/surrogate_timings_{{batch}}.parquet",  # beside the summary
    wildcard_constraints:
        batch=r"\d+",
    params:
        s=S,
        methods=",".join(f"surrogate:{ds}" for ds in NETS),
        models=lambda wildcards, input: ",".join(f"{ds}={m}" for ds, m in zip(NETS, input.models)),
        env=lambda wildcards, threads: threads_env(threads),
    threads: N["infer_threads"]  # torch's inference threads: the rule never runs more
    benchmark:
        f"{RES}/benchmarks/surrogate_study_{{batch}}.tsv",
    log:
        f"{RES}/logs/surrogate_study_{{batch}}.log",
    resources:
        **rule_resources("surrogate_study"),
    shell:
        "{params.env} repro study batch --batch {wildcards.batch} --n-batches {N[study_batches]} "
        "--n-maps {params.s[n_maps]} --map-seed {params.s[map_seed]} --size {params.s[map_size]} "
        "--crop-px {params.s[crop_px]} --source {params.s[source]} --methods {params.methods} "
        "--models {params.models} --table no --where street "
        "--k {params.s[k]} --eps {params.s[eps]} --max-sensors {params.s[max_sensors]} "
        "--summary {output.summary} --traces {output.traces} > {log} 2>&1"


def surrogate_tables(kind):
    return expand(f"{RES}/study/street/surrogate_{kind}_{{batch}}.parquet", batch=SUR_BATCHES)
