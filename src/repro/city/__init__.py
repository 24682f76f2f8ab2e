"""The Python API for real cities: map bundles in metres, placement and coverage with constraints given as
GeoDataFrames, geometries, arrays or paths, results as GeoDataFrames, files and rasters; a city in tiles.

:mod:`repro.city.bundle` (:class:`MapBundle`, :func:`read_map`, :func:`import_map`: the one path from
metres to domain units), :mod:`repro.city.design` (:func:`place`, :func:`coverage`, :func:`viewshed`
and their results), :mod:`repro.city.tiles` (a city in tiles, merged by two-round greedy). The same
functions are ``repro.read_map``, ``repro.place``, ... at the package's top.
"""
