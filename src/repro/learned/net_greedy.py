"""Algorithm 1 with the learned gain: the network chooses, the exact kernel keeps the score.

Each step the network predicts G_k and V_1..V_k on the whole map from (heights, Psi_1..k) of the
current set; the (1 - eps) rule picks uniformly (seeded) among the candidates not yet chosen whose
predicted gain is within eps of the best. The chosen sensor's viewshed then updates Psi exactly,
so every coverage number is exact whatever the network got wrong. The gain is the network's G
channel when the problem's weights are the ones it was trained with, and otherwise the V_i
channels recombined with the problem's weights (the paper's reason for predicting V_i); ``gain``
forces either. There is no saturation test (a prediction cannot tell): runs stop at the target or
at ``max_sensors``.
"""

from __future__ import annotations

import time

import numpy as np

from repro.base.errors import ReproError
from repro.placement.problem import Problem, Placement, check_run, start_fixed, Trace, choice_threshold

__all__ = ["surrogate_greedy"]


def surrogate_greedy(problem: Problem, model=None, eps: float = 0.01, target: float = 0.9, max_sensors: int = 200,
                     seed: int = 0, gain: str = "auto", progress=None) -> Placement:
    """Algorithm 1 choosing by ``model`` (a :class:`repro.learned.infer.Surrogate` or a model path)."""
    from repro.learned.infer import Surrogate, load_model

    if model is None:
        raise ReproError("method 'surrogate' needs a trained network: model=PATH (repro place --model PATH)")
    check_run(target, max_sensors, eps)
    if getattr(problem, "max_range", None) is not None:
        raise ReproError("the networks were trained on sensors without a range; use an exact method (lazy) with a range")
    if getattr(problem, "region", None) is not None:
        raise ReproError("the networks were trained on whole maps, not a region; use an exact method (lazy) with --region")
    if getattr(problem, "sensor_heights", None) is not None:
        raise ReproError("the networks were trained on one mount for every sensor; use an exact method (lazy) with a "
                         "mount per kind of place")
    net = model if isinstance(model, Surrogate) else load_model(model)
    if problem.directional:
        raise ReproError("the network predicts the gains of sensors that see all around; with a field of view "
                         "below 360 degrees use --method lazy (or greedy, stochastic, parallel, random)")
    if problem.k != net.k:
        raise ReproError(f"the network was trained for order {net.k}; run with --k {net.k}")
    same = len(problem.weights) == len(net.label_weights) and np.allclose(problem.weights, net.label_weights)
    if gain == "auto":
        gain = "G" if same else "V"
    if gain not in ("G", "V"):
        raise ReproError(f"gain must be 'auto', 'G' or 'V', got {gain!r}")
    if gain == "G" and not same:
        raise ReproError(f"the network's G channel is for weights {list(net.label_weights)}; use gain 'V' for "
                         f"weights {list(problem.weights)}")
    st = problem.state()
    cand = problem.candidates
    w = problem.weights
    rng = np.random.default_rng(seed)
    chosen = np.zeros(len(cand), dtype=bool)
    h32 = problem.heights.astype(np.float32)
    params = {"method": "surrogate", "eps": float(eps), "target": float(target), "max_sensors": int(max_sensors),
              "seed": int(seed), "gain": gain, "model": {k: net.meta.get(k) for k in ("setup", "n_parameters")}}
    trace = Trace(problem, "surrogate", params, progress)
    predicted, forward_s = [], 0.0
    reason = "max_sensors"
    if start_fixed(problem, st, trace, chosen, target):
        return trace.done("target", 0, extra={"predicted_gains": [], "forward_s": 0.0})
    for _ in range(int(max_sensors)):
        pool = np.flatnonzero(~chosen)
        if len(pool) == 0:
            reason = "saturated"
            break
        t = time.perf_counter()
        pred = net.predict(h32, st.psi, problem.top)
        forward_s += time.perf_counter() - t
        surface = pred[0] if gain == "G" else np.tensordot(w, pred[1:], axes=1)
        G = surface[cand[pool, 0], cand[pool, 1]]
        best = float(G.max())
        members = pool[G >= choice_threshold(best, eps)]
        x = int(members[rng.integers(len(members))])
        before = st.volumes() @ w
        chosen[x] = True
        st.add(x)
        exact = float(st.volumes() @ w - before)
        predicted.append(float(surface[cand[x, 0], cand[x, 1]]))
        frac = st.fractions()
        trace.record(cand[x], frac, exact)
        if frac[-1] >= target:
            reason = "target"
            break
    out = trace.done(reason, 0, extra={"predicted_gains": predicted, "forward_s": forward_s})
    out.timings["forward_s"] = forward_s
    return out


surrogate_greedy.method_name = "surrogate"  # its name in results and in repro.placement.problem.place
