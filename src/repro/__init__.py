"""repro: multiple-coverage sensor placement on urban height maps.

A reproduction of L. Taus and Y.-H. R. Tsai, "Optimizing Sensor Network Design for Multiple
Coverage". Conventions (units, visibility model, coverage definitions) follow DESIGN.md.

The Python API for real cities, at the top (as geopandas' and rasterio's)::

    import repro
    city = repro.import_map("bundled:helsinki", bbox=(24.940, 60.165, 24.945, 60.168))
    plan = repro.place(city, k=3, target=0.9, mount_m=4)
    plan.to_geodataframe(); plan.to_file("sensors.gpkg")
    repro.coverage(city, plan).raster().to_geotiff("coverage.tif")

Layers, lowest first (folders of the package; imports run one way, tests/test_imports.py):
base, engine, geodata, maps, placement, learned, city, analyses, interfaces.
"""

from repro.base.errors import ReproError, ReproWarning

__version__ = "0.1.0"

#: the API for real cities (repro.city), loaded on first use: ``import repro`` stays light for the
#: kernels (geopandas and rasterio load with it: about 1.4 s here)
_API = {"MapBundle": "repro.city.bundle", "read_map": "repro.city.bundle", "import_map": "repro.city.bundle",
        "place": "repro.city.design", "coverage": "repro.city.design", "viewshed": "repro.city.design",
        "PlacementResult": "repro.city.design", "CoverageResult": "repro.city.design", "Raster": "repro.city.design",
        "Progress": "repro.base.progress"}

__all__ = ["ReproError", "ReproWarning", *_API]


def __getattr__(name):
    if name in _API:
        import importlib

        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'repro' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_API))
