"""Placement: the placement problem and its methods (Algorithms 1 and 2, lazy, stochastic, random),
the paper's theory checked (bounds, exact optima), and tilings for maps too big for one run."""
