"""The learned gain (the paper's section 3.4): data, the FC-DenseNet, training, greedy with it.

- :mod:`repro.surrogate.data`: D_0, D_eps (Algorithm 1 runs, one chunk per map, a manifest with
  checksums, resumable) and D_+ (a view on both);
- :mod:`repro.surrogate.model`: FC-DenseNet with the paper's hyperparameters, and reduced ones;
- :mod:`repro.surrogate.train`: masked, normalized regression with Adam, checkpoints, validation;
  :class:`~repro.surrogate.infer.Surrogate` loads a trained network as a gain function;
- :mod:`repro.surrogate.greedy`: Algorithm 1 choosing by the network, coverage exact.

``python -m repro.surrogate data|plus|train ...`` runs each step (the workflow's rules call it).
"""
