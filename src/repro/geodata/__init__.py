"""Geodata: the metric model (metres <-> domain units), real cities in (OSM, footprints, DSM), masks and
sensor files read onto a map's grid, georeferenced files out."""
