"""The learned gain (the paper's section 3.4): data, the FC-DenseNet, training, greedy with it.

So far: the network (:mod:`repro.surrogate.model`).
"""
