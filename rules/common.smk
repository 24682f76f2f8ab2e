# Shared definitions: paths, the stamp's commit, notebook parameters from config.

import json
import math
import shlex

from repro.analyses import REGISTRY
from repro.analyses.reporting import PLOTLY_JS, stamp
from repro.base.errors import ReproError
from repro.base.isa import isa_env
from repro.maps.environments import crop_for_scale

def _derive_crops(cfg):
    """Every sampled map's crop (source pixels of 1 m per side) from the one scale,
    ``map_scale_m`` (metres per cell): repro.maps.environments.crop_for_scale, the one conversion."""
    scale = cfg["map_scale_m"]
    sections = {"map": ("size", cfg["map"]), "study": ("map_size", cfg["study"]),
                "surrogate": ("map_size", cfg["surrogate"])}
    sections.update({f"notebooks.{n}": ("map_size", cfg["notebooks"][n]) for n in ("visibility", "bounds")
                     if "map_size" in cfg["notebooks"].get(n, {})})
    for name, (key, sec) in sections.items():
        try:
            crop = crop_for_scale(sec[key], scale, f"{name}.{key}")
        except ReproError as err:
            raise ValueError(str(err)) from None
        items = list(sec.items())  # crop_px right after the size (the order a rule's params print in)
        at = [k for k, _ in items].index(key) + 1
        sec.clear()
        sec.update(items[:at] + [("crop_px", crop)] + items[at:])


_derive_crops(config)
PROFILE = config["profile"]
RES = f"results/{PROFILE}"
REPORTS = config["reports_dir"]
NOTEBOOKS = os.path.join(workflow.basedir, "notebooks")
COMMIT = stamp(PROFILE, cwd=workflow.basedir)["commit"]
# the reports of `snakemake -j2`, in the registry's order (the calibration has its own target)
ANALYSES = [a.name for a in REGISTRY.values() if a.in_all]


def nb_params(name, **extra):
    """papermill's -y argument: the notebook's parameters from config, plus paths and the stamp."""
    values = dict(config["notebooks"].get(name, {}), profile=PROFILE, commit=COMMIT, **extra)
    return "-y " + shlex.quote(json.dumps(values))


def threads_env(threads, torch_threads=None):
    """A rule's environment: its threads for numba and BLAS; torch's threads, fixed by the profile
    whatever -j gives the rule (a network's bits depend on them): ``torch_threads`` for training
    (surrogate.torch_threads), else surrogate.infer_threads; and the instruction set torch's
    kernels dispatch to (the profile's cpu_isa, repro.base.isa), for the same reason."""
    torch_threads = config["surrogate"]["infer_threads"] if torch_threads is None else torch_threads
    isa = " ".join(f"{k}={v}" for k, v in isa_env(config["cpu_isa"]).items())
    return (f"NUMBA_NUM_THREADS={threads} OMP_NUM_THREADS={threads} MKL_NUM_THREADS={threads} "
            f"REPRO_TORCH_THREADS={torch_threads} REPRO_CPU_ISA={config['cpu_isa']} {isa}").rstrip()


def rule_resources(name):
    """What rule ``name``'s job asks a cluster for (profiles/slurm): ``resources.default`` of the
    profile with ``resources.<name>`` over it: mem_mb (MB), runtime (minutes), gpu (count). A retry
    (the profile's ``retries``) asks ``resources.retry_factor`` times the memory and the time of the
    attempt before: a job the scheduler killed for its memory or its time limit comes back with
    room. A local run schedules only by threads."""
    res = dict(config["resources"]["default"])
    res.update(config["resources"].get(name, {}))
    factor = config["resources"]["retry_factor"]
    for key in ("mem_mb", "runtime"):
        res[key] = _scaled(res[key], factor)
    return res


def _scaled(base, factor):
    """A resource callable: ``base`` on the first attempt, times ``factor`` on each retry."""
    return lambda wildcards, attempt: int(math.ceil(base * factor ** (attempt - 1)))
