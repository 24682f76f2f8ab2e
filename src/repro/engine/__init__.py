"""The engine: visibility kernels (the viewshed sweep, its tables and streams) and the objective f_k."""
