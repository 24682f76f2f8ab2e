"""The learned gain (the paper's section 3.4): data, the FC-DenseNet, training, greedy with it.

- :mod:`repro.learned.data`: D_0, D_eps (Algorithm 1 runs, one chunk per map, a manifest with
  checksums, resumable) and D_+ (a view on both);
- :mod:`repro.learned.model`: FC-DenseNet with the paper's hyperparameters, and reduced ones;
- :mod:`repro.learned.train`: masked, normalized regression with Adam, checkpoints, validation;
  :class:`~repro.learned.infer.Surrogate` loads a trained network as a gain function;
- :mod:`repro.learned.net_greedy`: Algorithm 1 choosing by the network, coverage exact;
- :mod:`repro.learned.spectrum`: the datasets' geometry (the paper's principal value analysis);
- :mod:`repro.learned.pipeline`: the whole chain at toy size (tests and the surrogate report).

``repro surrogate data|plus|train ...`` runs each step (the workflow's rules call it).

Importing the package pins the instruction set torch's kernels dispatch to
(:func:`repro.base.isa.pin_cpu_isa`, ``avx2`` unless ``$REPRO_CPU_ISA`` says otherwise) before any
of its modules imports torch: the networks' bits are then the same on every x86 machine.
"""

from repro.base.isa import pin_cpu_isa

pin_cpu_isa()
