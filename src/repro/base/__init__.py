"""The base layer: the one error type, files (atomic writes, checked reads), progress reports."""
