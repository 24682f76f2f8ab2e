"""repro: multiple-coverage sensor placement on urban height maps.

A reproduction of L. Taus and Y.-H. R. Tsai, "Optimizing Sensor Network Design for Multiple
Coverage". Conventions (units, visibility model, coverage definitions) follow DESIGN.md.

Modules, data flowing one way:
environments -> visibility -> coverage -> (placement, study, plots); cli is the command line.
"""

from repro.errors import ReproError

__all__ = ["ReproError"]
__version__ = "0.1.0"
