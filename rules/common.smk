# Shared definitions: paths, the stamp's commit, notebook parameters from config.

import json
import shlex

from repro.analyses import REGISTRY
from repro.report import stamp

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


def threads_env(threads):
    """The rule's threads for numba and BLAS; torch's are the profile's own (surrogate.torch_threads,
    whatever -j gives the rule), since a network's bits depend on them."""
    return (f"NUMBA_NUM_THREADS={threads} OMP_NUM_THREADS={threads} MKL_NUM_THREADS={threads} "
            f"REPRO_TORCH_THREADS={config['surrogate']['torch_threads']}")
