"""One module of paths: where the repository keeps its inputs and where runs write.

Rules and notebooks take every path as a parameter; these are the defaults, relative to the
repository root (the parent of ``src/``).
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = ROOT / "notebooks"
PARAMS = ROOT / "params"
REPORTS = ROOT / "reports"
RESULTS = ROOT / "results"


def results_dir(profile: str) -> Path:
    """Generated data of one params profile: ``results/<profile>``."""
    return RESULTS / profile
