"""Interfaces: the one command tree (``repro ...``) over the library."""
