"""The CPU instruction set torch's kernels dispatch to, pinned so that a network's bits do not
depend on the machine.

On the CPU torch picks its kernels by the instruction set the machine offers: ATen's vectorized
kernels (``ATEN_CPU_CAPABILITY``), oneDNN's convolutions (``ONEDNN_MAX_CPU_ISA``) and MKL's BLAS
(``MKL_CBWR``, conditional numerical reproducibility) each read their own environment variable,
once, when first used. Measured on this project's machine (AMD EPYC, AVX2, torch 2.13.0): setting
any one of the three to another level changes the trained ci network's bytes, so all three are
pinned to one level, ``avx2`` by default (every x86-64 CPU since 2013-2015 has it; a machine with
AVX-512 then runs the same AVX2 kernels as one without). ``native`` leaves them to the machine.

The pin must be in the environment before torch's first kernel runs: :func:`pin_cpu_isa` is
called by :mod:`repro.learned.infer` before it imports torch, and the workflow's rules export the
same variables (``repro.base.isa.isa_env``) from the profile's ``cpu_isa``.
"""

from __future__ import annotations

import os

from repro.base.errors import ReproError

__all__ = ["CPU_ISA_ENV", "DEFAULT_ISA", "ISA_LEVELS", "isa_env", "pin_cpu_isa", "pinned_env"]

#: The variable that names the level (the workflow sets it from the profile's ``cpu_isa``).
CPU_ISA_ENV = "REPRO_CPU_ISA"
DEFAULT_ISA = "avx2"
#: Per level, the value each library reads (ATen, oneDNN, MKL).
ISA_LEVELS = {
    "default": {"ATEN_CPU_CAPABILITY": "default", "ONEDNN_MAX_CPU_ISA": "SSE41", "MKL_CBWR": "COMPATIBLE"},
    "avx2": {"ATEN_CPU_CAPABILITY": "avx2", "ONEDNN_MAX_CPU_ISA": "AVX2", "MKL_CBWR": "AVX2"},
    "avx512": {"ATEN_CPU_CAPABILITY": "avx512", "ONEDNN_MAX_CPU_ISA": "AVX512_CORE", "MKL_CBWR": "AVX512"},
    "native": {},
}
PINNED_VARS = ("ATEN_CPU_CAPABILITY", "ONEDNN_MAX_CPU_ISA", "MKL_CBWR")


def isa_env(isa: str) -> dict[str, str]:
    """The environment variables (name -> value) that pin torch's kernels to ``isa``: one of
    ``default`` (no vector extensions), ``avx2``, ``avx512`` or ``native`` (none set). A one-line
    :class:`ReproError` for another name."""
    key = str(isa).strip().lower()
    if key not in ISA_LEVELS:
        raise ReproError(f"cpu_isa must be one of {', '.join(ISA_LEVELS)}, got {isa!r} "
                         f"(set {CPU_ISA_ENV} or the profile's cpu_isa)")
    return dict(ISA_LEVELS[key])


def pin_cpu_isa(isa: str | None = None) -> str:
    """Put the pin into ``os.environ``: ``isa``, else ``$REPRO_CPU_ISA``, else ``avx2``. A level
    named (argument or variable) overrides the three variables; the default only fills those not
    set. Returns the level. Call before torch is imported."""
    named = isa if isa is not None else (os.environ.get(CPU_ISA_ENV, "").strip() or None)
    level = named or DEFAULT_ISA
    for var, value in isa_env(level).items():
        if named is not None:
            os.environ[var] = value
        else:
            os.environ.setdefault(var, value)
    os.environ.setdefault(CPU_ISA_ENV, level.lower())
    return level.lower()


def pinned_env() -> dict[str, str | None]:
    """What the pin is now: ``$REPRO_CPU_ISA`` and the three variables (None where unset), for the
    record a network keeps of what its bits depend on."""
    return {var: os.environ.get(var) for var in (CPU_ISA_ENV,) + PINNED_VARS}
