"""Placement: the paper's Algorithm 1 (eps-greedy), its lazy and stochastic accelerations,
Algorithm 2 (parallel greedy), and random placement.

Every method grows a sensor set on one :class:`Problem` and returns a :class:`Placement`: the
sensors in order, the order-1..k coverage after each step (of V_free and of the ceiling), the gain
of each chosen sensor, why it stopped, its parameters and timings.

Algorithm 1 (paper): each step computes G_k for every candidate and picks uniformly at random
(seeded) among those with ``G_k >= (1 - eps) * max G_k``. Lazy evaluation (Minoux; CELF) uses the
submodularity the paper proves: a candidate's last computed gain bounds its current one, so only
candidates whose bound reaches ``(1 - eps)`` times the best fresh gain are re-evaluated, in
parallel batches, until every member of the choice set is fresh. The choice set is then exactly
the brute-force one and, with bit-identical gains (:class:`repro.engine.objective.GainState`), lazy and
brute force place the same sensors for the same seed. Stochastic greedy (Mirzasoleiman et al.
2015) applies the same rule within a random sample of ``ceil(n / K * ln(1 / eps'))`` candidates
each step (evaluated lazily too, which changes no choice). The bounds start from each candidate's
visible volume, which the ceiling pass sweeps anyway, so the first step evaluates only the
candidates near the top instead of all of them.

Algorithm 2 (paper): k independent single-coverage (G_1) greedy sequences, each from a random first
sensor, each until its own order-1 coverage reaches ``1 - delta / k`` (``delta = 1 - target``);
their union is returned, listed round-robin. A location chosen by two sequences counts once.

Stopping (all methods): order-k coverage reaches ``target``; ``max_sensors`` placed; or saturation
(no candidate has positive gain). The sensors already chosen are never chosen again (adding a
location twice adds nothing to a set).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import asdict, dataclass, field

import numpy as np

from repro.engine import objective as cv
from repro.base.errors import ReproError, ReproWarning
from repro.base.checks import as_heights
from repro.base.progress import Progress
from repro.engine.viewsheds import (as_candidates, azimuth_list, candidate_cells, check_azimuth, check_fov,
                              kind_mounts, range_cells, sectors_for, sensor_heights, table_nbytes, total_viewshed)

__all__ = ["Problem", "Placement", "METHODS", "CLI_METHODS", "place", "bound_slack", "choice_threshold", "greedy", "lazy_greedy", "stochastic_greedy", "parallel_greedy", "random_placement"]

METHODS = ("greedy", "lazy", "stochastic", "parallel", "random")
#: the placement methods the CLI offers: METHODS and the network greedy (repro.learned.net_greedy)
CLI_METHODS = METHODS + ("surrogate",)


def bound_slack(n_cols: int) -> float:
    """How much a stale gain is inflated before it prunes a candidate (lazy evaluation).

    In real arithmetic a stale G_k bounds the fresh one (f_k is submodular). The kernels sum each
    map row in float32 (:func:`repro.engine.objective._row_sums`): ``n_cols`` non-negative terms, each
    rounded once, then summed in any order, so a computed row sum is within ``gamma = n u / (1 - n u)``
    (``u = 2^-24``, ``n = n_cols + 1``) of the exact one, relatively (Higham, Accuracy and
    Stability, 4.2); rows are added in float64 and weighted in float64 (``~1e-12``). A stale value
    computed low by gamma and a fresh one high by gamma give ``fresh <= stale (1 + gamma) / (1 - gamma)``,
    so the slack is ``2 gamma / (1 - gamma)`` plus 1e-12: 1.5e-5 at 128 columns, 6.1e-5 at 512.
    With it the lazy choice set is provably the brute-force one; a larger slack only costs evaluations.
    """
    n = int(n_cols) + 1
    u = 2.0**-24
    if n * u >= 0.5:
        raise ReproError(f"maps of {n_cols} columns are too wide for float32 row sums")
    gamma = n * u / (1.0 - n * u)
    return 2.0 * gamma / (1.0 - gamma) + 1e-12


def choice_threshold(best: float, eps: float) -> float:
    """The (1 - eps) rule, one definition for every method: candidates with a gain >= this value
    are the choice set. ``(1 - eps) * best`` for a best gain >= 0 (the paper's rule, as exact gains
    are); for a negative best (a network's prediction can be) ``(1 + eps) * best``, the same
    relative band below it."""
    b = float(best)
    return (1.0 - eps) * b if b >= 0 else (1.0 + eps) * b


# --------------------------------------------------------------------------------------------
# The problem: one map, its candidates, viewsheds (table or streamed), the ceiling
# --------------------------------------------------------------------------------------------


@dataclass
class Problem:
    """A map and everything the placement methods share on it.

    Build with :meth:`Problem.build`. ``table`` is the float32 g of every candidate when it fits
    in ``max_table_gib``; otherwise None and every evaluation sweeps afresh (streamed).
    """

    heights: np.ndarray
    candidates: np.ndarray
    k: int
    weights: np.ndarray
    top: float
    sensor_height: float
    where: str
    table: np.ndarray | None
    ceiling: np.ndarray  # order-1..k coverage of V_free by every candidate at once
    free_volume: float
    visible: np.ndarray  # (n,) volume each candidate sees alone: V_1(x, {}), an upper bound on every V_i(x, P)
    tiles: np.ndarray  # (n, words) uint64: the tiles each candidate sees into (see GainState)
    timings: dict = field(default_factory=dict)
    max_range: float | None = None  # horizontal range of every sensor, domain units (None: unlimited)
    region: np.ndarray | None = None  # (M, N) bool: only the free space above these cells counts
    fixed: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # existing sensors (candidate ids)
    sensor_heights: np.ndarray | None = None  # (n,) each candidate's mount, domain units
    window_cache_gib: float = 0.0  # ranged, streamed: memory for the windows of g (GainState)
    fov_deg: float = 360.0  # every sensor's horizontal field of view, degrees (360: all around)
    azimuths: np.ndarray | None = None  # (n,) each candidate's azimuth, degrees from north (NaN: all around)
    azimuth_set: np.ndarray | None = None  # the azimuths every candidate cell is offered, degrees
    sectors: tuple | None = None  # (sec, masks) for the kernels (repro.engine.viewsheds.sectors_for)
    tile_volumes: np.ndarray | None = None  # (n, T) float32: each candidate's visible volume per tile (lazy's tile bound)

    @property
    def directional(self) -> bool:
        """Do the sensors look one way (a field of view below 360 degrees)?"""
        return self.azimuths is not None

    def azimuth_of(self, i: int) -> float | None:
        """Candidate ``i``'s azimuth in degrees clockwise from north (None: it sees all around)."""
        if self.azimuths is None or np.isnan(self.azimuths[i]):
            return None
        return float(self.azimuths[i])

    @classmethod
    def build(
        cls,
        heights,
        k: int = 3,
        weights=None,
        top: float = 1.0,
        sensor_height: float = 0.0,
        where: str = "street",
        candidates=None,
        table: bool | None = None,
        max_table_gib: float = 4.0,
        model: str = "sweep",
        max_range: float | None = None,
        region=None,
        fixed=None,
        progress=None,
        fov_deg: float = 360.0,
        azimuths=None,
        fixed_azimuths=None,
    ) -> "Problem":
        """Check the inputs, pick candidates, build the table (or not) and the ceiling.

        ``table``: True forces the in-memory table, False the streamed path, None (default)
        uses the table when it needs at most ``max_table_gib``. ``model="r3"`` builds the table
        with the R3 reference instead of the sweep (slow; the table path only). ``max_range``: a
        horizontal range in domain units (:func:`repro.engine.viewsheds.viewshed`); a range at least the
        map's diagonal is no range, bit for bit.

        ``sensor_height``: one mount for every candidate, or ``{"street": s, "roof": r}`` (a mount
        per kind of place: street cells, heights == 0, and rooftops), or one per candidate.
        ``candidates``: an (n, 2) array of cells or an (M, N) bool mask of allowed cells.
        ``region``: an (M, N) bool mask; only the free space above it counts (V_free, coverage,
        gains, the ceiling). ``fixed``: (m, 2) cells of existing sensors, each a candidate; every
        method starts from them (Psi includes them) and never places them again.
        ``progress``: a :class:`repro.base.progress.Progress`, told the phases (build, ceiling).

        Directional sensors: ``fov_deg`` below 360 is a horizontal field of view, and a candidate
        is a cell and an azimuth: every candidate cell is offered ``azimuths`` (a whole number N:
        N azimuths evenly spaced clockwise from north, the first at 0; or a list of degrees;
        default ``ceil(360 / fov_deg)``, enough to look every way, at most 360), so every method
        chooses both.
        ``fixed_azimuths`` (m,) degrees gives the fixed sensors' azimuths (NaN: that one sees all
        around; None: all of them do); a fixed sensor whose azimuth is not offered joins the
        candidates as it is. With ``fov_deg`` 360 nothing changes, bit for bit.
        """
        h = as_heights(heights)
        if int(k) != k or k < 1:
            raise ReproError(f"k (the order of coverage) must be an integer >= 1, got {k!r}")
        k = int(k)
        w = cv.default_weights(k) if weights is None else cv.check_weights(weights, k)
        if np.any(np.diff(w) > 0):
            warnings.warn(
                f"weights {list(w)} increase somewhere: f_k is not submodular, the (1 - e^-1) bound does "
                "not hold and lazy evaluation is not exact (use greedy)",
                ReproWarning,
                stacklevel=2,
            )
        cv.check_top(h, top)
        if candidates is not None and np.ndim(candidates) == 2 and np.shape(candidates) == h.shape \
                and np.asarray(candidates).dtype == np.bool_:
            candidates = np.argwhere(candidates).astype(np.int64)  # a mask of allowed cells
        cand = candidate_cells(h, where) if candidates is None else as_candidates(h, candidates)
        if len(cand) == 0:
            raise ReproError("no candidate cell to place a sensor on")
        sh, shs = _mounts(sensor_height, h, cand)
        reg = None if region is None else cv.check_region(region, h.shape)
        fov = check_fov(fov_deg)
        az_set = _azimuth_set(azimuths, fov)
        if az_set is None:  # all around: a fixed sensor's azimuth means nothing
            fixed_ids = _fixed_ids(fixed, cand, h.shape)
            az_c = None
        else:
            cand, az_c, shs, fixed_ids = _directional(cand, az_set, sh, shs, fixed, fixed_azimuths, h)
        mount = sh if shs is None else shs
        max_range = None if range_cells(max_range, h.shape) < 0 else float(max_range)
        sectors = None if az_c is None else sectors_for(az_c, fov, h.shape, range_cells(max_range, h.shape))
        if max_range is not None and model != "sweep":
            raise ReproError(f"a range goes with the sweep visibility model, not {model!r}")
        timings = {}
        t = time.perf_counter()
        need = table_nbytes(h.shape, len(cand)) / 2**30
        use_table = need <= max_table_gib if table is None else bool(table)
        if model != "sweep" and not use_table:
            raise ReproError(f"the {model} visibility model needs the in-memory table (streamed is sweep only)")
        try:
            if progress is not None:
                progress.start("build")
            tab = total_viewshed(h, cand, mount, model=model, max_range=max_range, azimuths=az_c,
                                 fov_deg=fov) if use_table else None
            timings["viewsheds_s"] = time.perf_counter() - t
            t = time.perf_counter()
            if progress is not None:
                progress.start("ceiling")
            ceil_psi, visible, tiles, tvol = cv.ceiling_pass(h, cand, k, top, mount, table=tab, max_range=max_range,
                                                             region=reg, sectors=sectors, tile_volumes=True)
            timings["ceiling_s"] = time.perf_counter() - t
        except BaseException:
            if progress is not None:
                progress.end(failed=True)
            raise
        if progress is not None:
            progress.end()
        fv = cv.free_volume(h, top, reg)
        ceiling = cv.order_volumes(ceil_psi, top, reg) / fv
        # streamed: the budget the table would have had, less what the state holds anyway (per-row
        # sums of every candidate, sweep scratch), for a table of windows instead (each candidate's
        # g over its window, the map without a range; as many as fit, the first met first)
        held = cv.streamed_nbytes(h.shape, len(cand), k, max_range) + (0 if sectors is None else sectors[1].nbytes)
        wc = max(0.0, float(max_table_gib) - held / 2**30) if tab is None else 0.0
        return cls(h, cand, k, w, float(top), sh, where, tab, ceiling, fv, visible, tiles, timings, max_range, reg,
                   fixed_ids, shs, wc, fov, az_c, az_set, sectors, tvol)

    def state(self, k: int | None = None, share: int = 1, with_fixed: bool = True) -> cv.GainState:
        """A GainState tracking ``k`` orders (default the problem's) whose set holds the fixed
        (existing) sensors, if any (``with_fixed``), and nothing else (``share``: how many states
        split the memory for windows)."""
        st = cv.GainState(
            self.heights, self.candidates, self.k if k is None else k, self.top,
            self.sensor_height if self.sensor_heights is None else self.sensor_heights, self.table,
            self.tiles, max_range=self.max_range, region=self.region, window_cache_gib=self.window_cache_gib / share,
            sectors=self.sectors, tile_volumes=self.tile_volumes,
        )
        for x in self.fixed if with_fixed else ():
            st.add(int(x))
        return st

    def fixed_steps(self) -> tuple[list, list]:
        """The fixed sensors added one by one, in their order: (order-1..k coverage after each,
        the f_k increase each made), as :class:`Placement` records the new ones."""
        st = cv.GainState(
            self.heights, self.candidates, self.k, self.top,
            self.sensor_height if self.sensor_heights is None else self.sensor_heights, self.table,
            max_range=self.max_range, region=self.region, sectors=self.sectors,
        )
        cov, gains, prev = [], [], np.zeros(self.k)
        for x in self.fixed:
            st.add(int(x))
            frac = st.fractions()
            cov.append([float(v) for v in frac])
            gains.append(float(self.free_volume * np.dot(self.weights, frac - prev)))
            prev = frac
        return cov, gains

    def parameters(self) -> dict:
        out = {
            "k": self.k,
            "weights": [float(v) for v in self.weights],
            "top": self.top,
            "sensor_height": self.sensor_height,
            "candidates": self.where,
            "n_candidates": int(len(self.candidates)),
            "map_shape": list(self.heights.shape),
            "streamed": self.table is None,
        }
        if self.max_range is not None:  # only when set: results without a range stay byte for byte as before
            out["max_range"] = self.max_range
        if self.region is not None:
            out["region_cells"] = int(self.region.sum())
        if len(self.fixed):
            out["n_fixed"] = int(len(self.fixed))
        if self.directional:  # only for directional sensors: results of all-round ones stay as they were
            out["fov_deg"] = self.fov_deg
            out["azimuths"] = int(len(self.azimuth_set))
            out["azimuth_set_deg"] = [float(a) for a in self.azimuth_set]
        return out


def _mounts(sensor_height, h, cand):
    """(the mount as given: a float, or {"street": s, "roof": r}; each candidate's, (n,) float64)."""
    if isinstance(sensor_height, dict):
        shs = kind_mounts(sensor_height, h, cand)  # checks the kinds and values
        return {kind: float(sensor_height[kind]) for kind in ("street", "roof") if kind in sensor_height}, shs
    if np.ndim(sensor_height) == 0:
        try:
            sh = float(sensor_height)
        except (TypeError, ValueError):
            raise ReproError(f"sensor height must be a finite number >= 0, got {sensor_height!r}") from None
        if not np.isfinite(sh) or sh < 0:
            raise ReproError(f"sensor height must be a finite number >= 0, got {sensor_height!r}")
        return sh, None
    return "per candidate", sensor_heights(sensor_height, len(cand))


def _azimuth_set(azimuths, fov: float) -> np.ndarray | None:
    """The azimuths offered to every candidate cell, degrees: None for sensors that see all
    around (fov 360, where more than one azimuth is an error: they would be the same sensor)."""
    if fov >= 360.0:
        if azimuths is None or (np.ndim(azimuths) == 0 and not isinstance(azimuths, bool) and azimuths == 1):
            return None
        raise ReproError("azimuths need a field of view below 360 degrees (--fov-deg): a sensor that sees all "
                         "around is the same whichever way it looks")
    if azimuths is None:  # enough to look every way, at most one a degree
        return azimuth_list(min(360, int(math.ceil(360.0 / fov - 1e-9))))
    if np.ndim(azimuths) == 0:
        return azimuth_list(azimuths)
    vals = sorted({check_azimuth(a) for a in np.asarray(azimuths, dtype=object).ravel()})
    if not vals:
        raise ReproError("give at least one azimuth")
    return np.asarray(vals, dtype=np.float64)


def _directional(cells, az_set, sh, shs, fixed, fixed_azimuths, h):
    """Candidates for directional sensors: each candidate cell once per azimuth of ``az_set``,
    cell-major (a cell's azimuths consecutive: they share one sweep); the fixed sensors as
    candidate ids, those with an azimuth not offered (or none: all around) appended as they are.
    Returns (candidates, azimuths (n,), mounts (n,) or None, fixed ids)."""
    n_az = len(az_set)
    cand = np.repeat(cells, n_az, axis=0)
    az_c = np.tile(az_set, len(cells))
    shs_c = None if shs is None else np.repeat(shs, n_az)
    cell_ids = _fixed_ids(fixed, cells, h.shape, unique=False)  # checks each is on a candidate cell
    if not len(cell_ids):
        return cand, az_c, shs_c, np.zeros(0, dtype=np.int64)
    if fixed_azimuths is None:
        faz = np.full(len(cell_ids), np.nan)
    else:
        faz = np.asarray(fixed_azimuths, dtype=np.float64).ravel()
        if len(faz) != len(cell_ids):
            raise ReproError(f"need one azimuth per fixed sensor ({len(cell_ids)}), got {len(faz)}")
        faz = np.array([np.nan if np.isnan(a) else check_azimuth(a) for a in faz])
    extra_cells, extra_az, extra_sh, ids, seen = [], [], [], [], set()
    for u, a in zip(cell_ids, faz):
        key = (int(u), None if np.isnan(a) else float(a))
        if key in seen:
            continue
        seen.add(key)
        hit = np.flatnonzero(az_set == a) if not np.isnan(a) else []
        if len(hit):
            ids.append(int(u) * n_az + int(hit[0]))
        else:
            ids.append(len(cand) + len(extra_cells))
            extra_cells.append(cells[u])
            extra_az.append(a)
            extra_sh.append(None if shs is None else shs[u])
    if extra_cells:
        cand = np.concatenate([cand, np.asarray(extra_cells, dtype=np.int64).reshape(-1, 2)])
        az_c = np.concatenate([az_c, np.asarray(extra_az, dtype=np.float64)])
        if shs_c is not None:
            shs_c = np.concatenate([shs_c, np.asarray(extra_sh, dtype=np.float64)])
    return np.ascontiguousarray(cand), az_c, shs_c, np.asarray(ids, dtype=np.int64)


def _fixed_ids(fixed, cand, shape, unique: bool = True) -> np.ndarray:
    """Candidate ids of the fixed (existing) sensors ``fixed`` ((m, 2) cells), in their order;
    each must be on the map and a candidate cell; a cell given twice is one sensor."""
    if fixed is None:
        return np.zeros(0, dtype=np.int64)
    f = np.asarray(fixed)
    if f.size == 0:
        return np.zeros(0, dtype=np.int64)
    if f.ndim != 2 or f.shape[1] != 2 or not np.issubdtype(f.dtype, np.integer):
        raise ReproError("fixed sensors must be an (m, 2) integer array of ROW, COL cells")
    M, N = shape
    ids = np.full(M * N, -1, dtype=np.int64)
    ids[cand[:, 0] * N + cand[:, 1]] = np.arange(len(cand))
    out, seen = [], set()
    for j, (r, c) in enumerate(f):
        if not (0 <= r < M and 0 <= c < N):
            raise ReproError(f"fixed sensor {j + 1} at row {r}, col {c} is off the {M} x {N} map")
        i = ids[r * N + c]
        if i < 0:
            raise ReproError(f"fixed sensor {j + 1} at row {r}, col {c} is on a cell the candidates exclude (a building, "
                             "or outside --candidates); allow it with --candidates or --anywhere")
        if not unique or int(i) not in seen:
            seen.add(int(i))
            out.append(int(i))
    return np.asarray(out, dtype=np.int64)


# --------------------------------------------------------------------------------------------
# The result
# --------------------------------------------------------------------------------------------


@dataclass
class Placement:
    """What a placement method did, step by step.

    ``coverage[j]`` holds the order-1..k fractions of V_free after ``j + 1`` sensors;
    ``coverage_of_ceiling`` the same divided by the ceiling; ``gains[j]`` the G_k of sensor j
    when it was chosen (for Algorithm 2: the G_1 within its own sequence).
    """

    method: str
    sensors: list
    coverage: list
    coverage_of_ceiling: list
    gains: list
    stop_reason: str
    ceiling: list
    parameters: dict
    timings: dict
    n_evaluations: int
    extra: dict = field(default_factory=dict)
    fixed_sensors: list = field(default_factory=list)  # existing sensors, [[row, col], ...]: not in ``sensors``
    fixed_coverage: list | None = None  # order-1..k coverage of the fixed sensors alone
    azimuths_deg: list | None = None  # directional sensors: each one's azimuth, placement order (None: all around)
    fixed_azimuths_deg: list | None = None  # the fixed sensors' azimuths (None for one that sees all around)

    @property
    def n_sensors(self) -> int:
        return len(self.sensors)

    def final(self) -> np.ndarray:
        if self.coverage:
            return np.asarray(self.coverage[-1])
        return np.asarray(self.fixed_coverage) if self.fixed_coverage else np.zeros(len(self.ceiling))

    def sensors_needed(self, target: float, order: int | None = None) -> int | None:
        """Sensors needed for order-``order`` coverage >= ``target`` (None: not reached)."""
        i = (order or len(self.ceiling)) - 1
        if self.fixed_coverage and self.fixed_coverage[i] >= target:
            return 0  # the fixed sensors reach it: no new one is needed
        for j, row in enumerate(self.coverage):
            if row[i] >= target:
                return j + 1
        return None

    def to_dict(self) -> dict:
        d = asdict(self)
        d["n_sensors"] = self.n_sensors
        if not self.fixed_sensors:  # without fixed sensors a result is what it always was
            del d["fixed_sensors"], d["fixed_coverage"]
        else:
            d["n_fixed"] = len(self.fixed_sensors)
        if self.azimuths_deg is None:  # all-round sensors: a result is what it always was
            del d["azimuths_deg"]
        if self.azimuths_deg is None or not self.fixed_sensors:
            del d["fixed_azimuths_deg"]
        return d


class Trace:
    """Records each step of a run."""

    def __init__(self, problem: Problem, method: str, params: dict, progress=None):
        self.problem = problem
        self.method = method
        self.params = params
        self.sensors, self.coverage, self.gains, self.azimuths = [], [], [], []
        self.t0 = time.perf_counter()
        self.progress = progress
        self.base = None  # coverage of the fixed sensors, before the first new one

    def start(self, fractions):
        """The coverage the fixed sensors give (the state every method starts from)."""
        self.base = [float(v) for v in fractions]

    def record(self, cell, fractions, gain=None, azimuth=None):
        """One placed sensor and the order-1..k coverage after it. Its gain is recorded as the
        increase of f_k it made, V_free * w . (fractions - previous fractions), from Psi in float64
        (so the gains sum to f_k of the set; ``gain``, a method's own estimate, is not kept: the
        (1 - eps) rule may choose below the best G_k, and Algorithm 2 scores by its sequences).
        ``azimuth``: a directional sensor's, in degrees (kept as the result's ``azimuths_deg``)."""
        p = self.problem
        prev = np.asarray(self.coverage[-1] if self.coverage else (self.base or np.zeros(len(fractions))))
        w = np.asarray(p.weights, dtype=np.float64)[: len(fractions)]
        self.sensors.append([int(cell[0]), int(cell[1])])
        self.azimuths.append(None if azimuth is None else float(azimuth))
        self.coverage.append([float(v) for v in fractions])
        self.gains.append(float(p.free_volume * np.dot(w, np.asarray(fractions, dtype=np.float64) - prev)))
        if self.progress is not None:
            self.progress.update(1)
            self.progress.set_postfix_str(f"order-{len(fractions)} {100 * fractions[-1]:.1f}%")
            if isinstance(self.progress, Progress):
                self.progress.placed(len(self.sensors), fractions[-1])

    def done(self, reason: str, n_evaluations: int, extra=None) -> Placement:
        p = self.problem
        ceil = np.asarray(p.ceiling)
        with np.errstate(divide="ignore", invalid="ignore"):
            of_ceiling = [[float(v) for v in np.where(ceil > 0, np.asarray(c) / ceil, 0.0)] for c in self.coverage]
        timings = dict(p.timings)
        timings["placement_s"] = time.perf_counter() - self.t0
        fixed = [[int(v) for v in p.candidates[x]] for x in p.fixed]
        return Placement(
            method=self.method,
            sensors=self.sensors,
            coverage=self.coverage,
            coverage_of_ceiling=of_ceiling,
            gains=self.gains,
            stop_reason=reason,
            ceiling=[float(v) for v in ceil],
            parameters={**p.parameters(), **self.params},
            timings=timings,
            n_evaluations=int(n_evaluations),
            extra=extra or {},
            fixed_sensors=fixed,
            fixed_coverage=self.base if fixed else None,
            azimuths_deg=list(self.azimuths) if p.directional else None,
            fixed_azimuths_deg=[p.azimuth_of(x) for x in p.fixed] if p.directional else None,
        )


def start_fixed(problem: Problem, st, trace: Trace, chosen: np.ndarray, target: float) -> bool:
    """Start a run from the fixed sensors (``st`` holds them, from problem.state()): mark them
    chosen, record their coverage as the trace's start. True when they reach the target already."""
    if not len(problem.fixed):
        return False
    chosen[problem.fixed] = True
    frac = st.fractions()
    trace.start(frac)
    return bool(frac[-1] >= target)


def check_run(target: float, max_sensors: int, eps: float) -> None:
    if not (0 < target <= 1):
        raise ReproError(f"target must be in (0, 1] (a fraction of the free volume), got {target!r}")
    if int(max_sensors) != max_sensors or max_sensors < 1:
        raise ReproError(f"max sensors must be a whole number >= 1, got {max_sensors!r}")
    if not (0 <= eps < 1):
        raise ReproError(f"eps must be in [0, 1), got {eps!r}")


def _choose(G: np.ndarray, pool: np.ndarray, eps: float, rng: np.random.Generator) -> tuple[int, float]:
    """Uniform among ``pool`` (sorted candidate ids) with G >= (1 - eps) * max; (candidate, G)."""
    best = float(G.max())
    members = pool[G >= choice_threshold(best, eps)]
    pick = int(members[rng.integers(len(members))])
    return pick, best


# --------------------------------------------------------------------------------------------
# Algorithm 1 and its accelerations
# --------------------------------------------------------------------------------------------


def greedy(problem: Problem, eps: float = 0.01, target: float = 0.9, max_sensors: int = 200, seed: int = 0,
           incremental: bool = True, progress=None, observer=None) -> Placement:
    """Algorithm 1 by brute force: every candidate's exact G_k, every step.

    ``incremental`` (default) reuses each candidate's partial sums over the rows of Psi that the
    last sensor left unchanged; ``incremental=False`` recomputes every row, the textbook cost.
    Both give the same bits. ``observer(state, pool, V)``, if given, sees every step before the
    choice: the GainState, the candidates not yet chosen and their exact V_1..V_k (the training
    data of the learned gain are these)."""
    return _greedy(problem, eps, target, max_sensors, seed, "greedy" if incremental else "greedy_full", progress,
                   observer=observer)


def lazy_greedy(problem: Problem, eps: float = 0.01, target: float = 0.9, max_sensors: int = 200, seed: int = 0,
                batch: int | None = None, progress=None) -> Placement:
    """Algorithm 1 with lazy evaluation: the same sensors as :func:`greedy`, fewer evaluations."""
    return _greedy(problem, eps, target, max_sensors, seed, "lazy", progress, batch=batch)


def _greedy(problem, eps, target, max_sensors, seed, mode, progress, batch=None, sample=None, observer=None):
    check_run(target, max_sensors, eps)
    st = problem.state()
    w = problem.weights
    n = len(problem.candidates)
    rng = np.random.default_rng(seed)
    params = {"method": mode.replace("greedy_full", "greedy"), "eps": float(eps), "target": float(target), "max_sensors": int(max_sensors),
              "seed": int(seed)}
    if sample is not None:
        params["sample_size"] = int(sample)
    if mode.startswith("greedy"):
        params["incremental"] = mode == "greedy"
    trace = Trace(problem, params["method"], params, progress)
    chosen = np.zeros(n, dtype=bool)
    # lazy: the last computed G_k bounds the current one; before any, G_k(x, {}) = w_1 V_1(x, {})
    # (with fixed sensors too: a gain only shrinks as the set grows)
    bound = problem.visible * w[0]
    batch = batch or _batch(n)
    reason = "max_sensors"
    if start_fixed(problem, st, trace, chosen, target):
        return trace.done("target", st.n_evaluations)
    n_chosen = int(chosen.sum())
    shortlist = _Shortlist(bound, chosen) if mode == "lazy" else None
    for _ in range(int(max_sensors)):
        if mode in ("greedy", "greedy_full"):
            pool = np.flatnonzero(~chosen)
            V = st.evaluate(pool, full=mode == "greedy_full")
            if observer is not None:
                observer(st, pool, V)
            G = V @ w
        elif shortlist is not None:
            pool, G = _lazy_choice_set(st, w, bound, n - n_chosen, eps, batch, shortlist)
        else:
            remaining = np.flatnonzero(~chosen)
            pool = remaining
            if mode == "stochastic":  # the same (1 - eps) rule, within a random sample, lazily
                pool = np.sort(rng.choice(remaining, size=min(sample, len(remaining)), replace=False))
            pool, G = _lazy_choice_set(st, w, bound, pool, eps, batch)
            if mode == "stochastic" and (len(pool) == 0 or G.max() <= 0) and len(remaining) > sample:
                # nothing in the sample gains: saturation is a property of every candidate left, so
                # the step falls back to the whole pool (lazily: one evaluation of each non-zero bound)
                pool, G = _lazy_choice_set(st, w, bound, remaining, eps, batch)
                params["full_pool_steps"] = params.get("full_pool_steps", 0) + 1
        if len(pool) == 0 or G.max() <= 0:
            reason = "saturated"
            break
        x, gx = _choose(G, pool, eps, rng)
        chosen[x] = True
        n_chosen += 1
        st.add(x)
        frac = st.fractions()
        trace.record(problem.candidates[x], frac, gx, problem.azimuth_of(x))
        if frac[-1] >= target:
            reason = "target"
            break
    return trace.done(reason, st.n_evaluations)


def _top_order(vals, pool, k):
    """A prefix, of at least min(k, len(pool)) candidates, of ``pool[argsort(-vals, stable)]``
    (``vals`` the bounds of ``pool``): the candidates by decreasing bound, ties by increasing id
    (``pool`` is sorted). Only the top of the order is sorted (a partition finds it), so a step
    costs O(n + k log k), not O(n log n), on a map with a million candidates."""
    if k >= len(pool):
        return pool[np.argsort(-vals, kind="stable")]
    v = np.partition(vals, len(vals) - k)[len(vals) - k]  # the k-th largest bound
    sel = np.flatnonzero(vals >= v)  # every tie at the cut too: a prefix of the full order
    return pool[sel[np.argsort(-vals[sel], kind="stable")]]


class _Shortlist:
    """The candidates not chosen yet whose bounds are the highest, kept across the steps of lazy
    greedy so that a step costs its evaluations, not a pass over every candidate.

    Bounds only decrease, so the candidates that had a bound >= ``cut`` when the list was drawn
    are all that can have one now: those of them still >= ``cut``, sorted by decreasing bound
    (ties by id), are exactly a prefix of the order of every remaining candidate (what
    :func:`_top_order` gives). When a step needs more of the order, the list is drawn again."""

    def __init__(self, bound, chosen):
        self.bound, self.chosen = bound, chosen
        self.ids = np.zeros(0, dtype=np.int64)
        self.cut = np.inf
        self.n = int(len(bound) - chosen.sum())

    def step(self, n_remaining: int):
        """The order as this step starts: a callable want -> a prefix of >= min(want, n) candidates.
        Every prefix is of the bounds as the step started, however many the step has refreshed since
        (they are all on the list: a step evaluates only candidates of the order it was given)."""
        self.n = n_remaining
        self.ids = self.ids[~self.chosen[self.ids]]
        at_start = {"ids": self.ids, "vals": self.bound[self.ids]}  # the list's bounds as the step starts

        def prefix(want):
            ids, vals = at_start["ids"], at_start["vals"]
            ok = vals >= self.cut
            if int(ok.sum()) >= min(want, self.n):
                sel = ids[ok]
                return sel[np.argsort(-vals[ok], kind="stable")]
            # draw the list again: every remaining candidate's bound as the step started (those
            # refreshed in this step are on the list, whose values at the start are at hand)
            pool = np.flatnonzero(~self.chosen)
            pv = self.bound[pool]
            pv[np.searchsorted(pool, ids)] = vals
            order = _top_order(pv, pool, max(want, 4096))
            new_ids = np.sort(order)
            at_start["ids"], at_start["vals"] = new_ids, pv[np.searchsorted(pool, new_ids)]
            self.ids = new_ids
            self.cut = float(pv[np.searchsorted(pool, order[-1])]) if len(order) < self.n else -np.inf
            return order

        return prefix


def _lazy_choice_set(st: cv.GainState, w, bound, pool, eps, batch, shortlist=None):
    """Among candidates ``pool``, evaluate in decreasing order of their bounds until every one
    that can be in the (1 - eps) choice set is fresh; ``bound`` is updated in place.
    Returns (fresh candidate ids sorted, their G_k): the choice set of ``pool`` is among them.
    ``shortlist`` (a :class:`_Shortlist`; ``pool`` then is the number of remaining candidates)
    gives the same order without a pass over every candidate."""
    if shortlist is not None:
        n_pool = int(pool)
        order_of = shortlist.step(n_pool)
    else:
        n_pool = len(pool)
        vals = bound[pool]  # the bounds as the step starts: the order is theirs, as one stable sort would give

        def order_of(want):
            return _top_order(vals, pool, want)
    want = 16 * batch
    order = order_of(want)
    fresh_ids, fresh_G = [], []
    best = -np.inf
    slack = bound_slack(st.heights.shape[1])
    for pos in range(0, n_pool, batch):
        while len(order) < min(pos + batch, n_pool):
            want *= 8  # the prefix ran out before the bar: a longer prefix of the same order
            order = order_of(want)
        nxt = order[pos : pos + batch]
        n_kept = len(nxt)  # of this batch, those whose bound reaches the bar (the later ones' do not when short)
        if fresh_ids:
            # bounds are sorted, so once one falls short of the bar every later one does too
            bar = choice_threshold(best, eps)
            keep = bound[nxt] * (1 + slack) >= bar
            if best <= 0:  # a zero bound stays zero (monotone): it cannot lift the best above 0
                keep &= bound[nxt] > 0
            nxt = nxt[keep]
            n_kept = len(nxt)
            if len(nxt) == 0:
                break
            tb = st.tile_bound(nxt, w)
            if tb is not None:  # a second bound, from what each tile can still gain: no sweep needed
                np.minimum(bound[nxt], tb, out=tb)
                bound[nxt] = tb
                live = tb * (1 + slack) >= bar
                if best <= 0:
                    live &= tb > 0
                nxt = nxt[live]
        if len(nxt):
            G = st.evaluate(nxt) @ w
            bound[nxt] = G
            fresh_ids.append(nxt)
            fresh_G.append(G)
            best = max(best, float(G.max()))
        if n_kept < batch:
            break
    if not fresh_ids:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    ids = np.concatenate(fresh_ids)
    G = np.concatenate(fresh_G)
    o = np.argsort(ids)
    return ids[o], G[o]


def stochastic_greedy(problem: Problem, eps: float = 0.01, target: float = 0.9, max_sensors: int = 200,
                      seed: int = 0, sample_eps: float = 0.01, expected_sensors: int | None = None,
                      progress=None) -> Placement:
    """Stochastic greedy: each step, the (1 - eps) rule on a random sample of
    ``ceil(n / K * ln(1 / sample_eps))`` candidates, K = ``expected_sensors`` (default max_sensors)."""
    if not (0 < sample_eps < 1):
        raise ReproError(f"sample eps must be in (0, 1), got {sample_eps!r}")
    K = int(expected_sensors or max_sensors)
    n = len(problem.candidates)
    s = min(n, max(1, math.ceil(n / K * math.log(1.0 / sample_eps))))
    return _greedy(problem, eps, target, max_sensors, seed, "stochastic", progress, sample=s)


# --------------------------------------------------------------------------------------------
# Algorithm 2
# --------------------------------------------------------------------------------------------


def parallel_greedy(problem: Problem, eps: float = 0.01, target: float = 0.9, max_sensors: int = 200,
                    seed: int = 0, batch: int | None = None, stop_at_target: bool = True,
                    progress=None) -> Placement:
    """Algorithm 2: k independent lazy G_1 greedy sequences, merged round-robin.

    With ``stop_at_target`` (default) the run ends as soon as the round-robin union reaches the
    target, which gives the same count of sensors needed as running every sequence to its goal
    (``stop_at_target=False``, the paper's termination) and reading the trace."""
    check_run(target, max_sensors, eps)
    k = problem.k
    n = len(problem.candidates)
    delta = 1.0 - target
    goal = 1.0 - delta / k
    w1 = np.ones(1)
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(k)]
    # each sequence starts empty (a fixed sensor shared by all k of them would count k times towards
    # their goals but once in the union) and never takes a fixed sensor; the union starts from them
    states = [problem.state(k=1, share=k + 1, with_fixed=False) for _ in range(k)]
    chosen = [np.zeros(n, dtype=bool) for _ in range(k)]
    bounds = [problem.visible.copy() for _ in range(k)]  # G_1(x, {}) bounds every later G_1
    running = [True] * k
    seq_sensors = [[] for _ in range(k)]
    seq_stop = [None] * k
    batch = batch or _batch(n)
    union = problem.state(share=k + 1)
    in_union = np.zeros(n, dtype=bool)
    params = {"method": "parallel", "eps": float(eps), "target": float(target), "max_sensors": int(max_sensors),
              "seed": int(seed), "sequence_goal": goal, "stop_at_target": bool(stop_at_target)}
    trace = Trace(problem, "parallel", params, progress)
    duplicates = 0
    reason = None
    if start_fixed(problem, union, trace, in_union, target):
        reason = "target"
    for c in chosen:  # every sequence starts from the fixed sensors (problem.state() holds them)
        c[problem.fixed] = True
    while reason is None and any(running):
        for i in range(k):
            if not running[i]:
                continue
            st = states[i]
            if not seq_sensors[i]:
                if len(problem.fixed):  # a random first sensor among those not yet placed
                    free = np.flatnonzero(~chosen[i])
                    x = int(free[rngs[i].integers(len(free))])
                else:
                    x = int(rngs[i].integers(n))
                gx = float(st.evaluate([x])[0, 0])
            else:
                pool, G = _lazy_choice_set(st, w1, bounds[i], np.flatnonzero(~chosen[i]), eps, batch)
                if len(pool) == 0 or G.max() <= 0:
                    running[i], seq_stop[i] = False, "saturated"
                    continue
                x, gx = _choose(G, pool, eps, rngs[i])
            chosen[i][x] = True
            g = st.g(x)
            st.add(x, g)
            seq_sensors[i].append(x)
            if st.fractions()[0] >= goal:
                running[i], seq_stop[i] = False, "goal"
            if in_union[x]:
                duplicates += 1
                continue
            in_union[x] = True
            union.add(x, g)
            trace.record(problem.candidates[x], union.fractions(), gx, problem.azimuth_of(x))
            if stop_at_target and trace.coverage[-1][-1] >= target:
                reason = "target"
                break
            if len(trace.sensors) >= max_sensors:
                reason = "max_sensors"
                break
    if reason is None:
        reached = trace.coverage and trace.coverage[-1][-1] >= target
        reason = "target" if reached else ("saturated" if "saturated" in seq_stop else "sequences_done")
    extra = {
        "sequences": [[problem.candidates[x].tolist() for x in s] for s in seq_sensors],
        "sequence_stop": seq_stop,
        "duplicates": duplicates,
    }
    return trace.done(reason, sum(s.n_evaluations for s in states) + union.n_evaluations, extra)


# --------------------------------------------------------------------------------------------
# Random placement
# --------------------------------------------------------------------------------------------


def random_placement(problem: Problem, target: float = 0.9, max_sensors: int = 200, seed: int = 0,
                     progress=None) -> Placement:
    """Street cells (candidates) uniformly without replacement, seeded, until the stop rule."""
    check_run(target, max_sensors, 0.0)
    st = problem.state()
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(problem.candidates))
    trace = Trace(problem, "random", {"method": "random", "target": float(target),
                                       "max_sensors": int(max_sensors), "seed": int(seed)}, progress)
    chosen = np.zeros(len(problem.candidates), dtype=bool)
    if start_fixed(problem, st, trace, chosen, target):
        return trace.done("target", 0)
    order = order[~chosen[order]][: int(max_sensors)]  # the fixed sensors are placed already
    w = problem.weights
    reason = "max_sensors"
    f_prev = 0.0
    for x in order:
        st.add(int(x))
        vol = st.volumes()
        f = float(w @ vol)
        trace.record(problem.candidates[x], vol / st.free_volume, f - f_prev, problem.azimuth_of(x))
        f_prev = f
        if vol[-1] / st.free_volume >= target:
            reason = "target"
            break
    else:
        if len(order) < max_sensors:
            reason = "candidates_exhausted"  # (the fixed sensors count as placed)
    return trace.done(reason, 0)


# --------------------------------------------------------------------------------------------


def _batch(n_candidates: int) -> int:
    """Lazy greedy's batch: candidates evaluated in one parallel call. At least 64 (32 a thread);
    on large maps up to 1024 (n / 256): a step there re-evaluates thousands, and batches that
    small leave the threads idle between calls (512^2 with a range of 50 cells: 41 s with 64,
    30 s with 1024, 12% more evaluations; the same sensors, as any batch gives)."""
    return int(min(1024, max(64, 32 * _threads(), int(n_candidates) // 256)))


def _threads() -> int:
    import numba

    return numba.get_num_threads()


def place(problem: Problem, method: str, budget: int | None = None, **kwargs) -> Placement:
    """Run a placement method: a name of METHODS, or a method function with their signature
    (``fn(problem, **kwargs) -> Placement``; the network greedy,
    :func:`repro.learned.net_greedy.surrogate_greedy`, is passed so: this module knows no network).

    ``budget``: the sensors in all, the fixed ones included: the method places ``budget - fixed``
    new sensors (fewer only if coverage saturates, or reaches a ``target`` given with it; the target
    defaults to 1 then), the paper's f_k maximized at a fixed count. Without it a method places
    the fewest sensors it finds for ``target`` (at most ``max_sensors``).
    """
    if callable(method):
        run, name = method, getattr(method, "method_name", getattr(method, "__name__", "method"))
    elif method in METHODS:
        run, name = None, method
    else:
        hint = " (the network greedy: pass repro.learned.net_greedy.surrogate_greedy as the method)" \
            if method == "surrogate" else ""
        raise ReproError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}{hint}")
    if budget is not None:
        if isinstance(budget, bool) or int(budget) != budget or budget < 0:
            raise ReproError(f"the budget must be a whole number of sensors >= 0, got {budget!r}")
        n_fixed = len(problem.fixed)
        if budget < n_fixed:
            raise ReproError(f"a budget of {int(budget)} sensors is below the {n_fixed} fixed sensors it includes; "
                             f"give a --budget of at least {n_fixed}")
        kwargs["max_sensors"] = int(budget) - n_fixed
        kwargs.setdefault("target", 1.0)
        if kwargs["max_sensors"] == 0:  # the budget is spent on the fixed sensors: nothing to place
            if name == "surrogate" and "model" not in kwargs:
                raise ReproError("method 'surrogate' needs a trained network: model=PATH (repro place --model PATH)")
            check_run(kwargs["target"], 1, kwargs.get("eps", 0.0))
            params = {"method": name, **{key: kwargs[key] for key in ("eps", "target", "seed", "sample_eps")
                                           if key in kwargs}, "max_sensors": 0}
            trace = Trace(problem, name, params)
            trace.start(problem.state().fractions())
            result = trace.done("budget", 0)
        else:
            result = place(problem, method, **kwargs)
            if result.stop_reason == "max_sensors":
                result.stop_reason = "budget"
        result.parameters["budget"] = int(budget)
        return result
    funcs = {
        "greedy": greedy,
        "lazy": lazy_greedy,
        "stochastic": stochastic_greedy,
        "parallel": parallel_greedy,
        "random": random_placement,
    }
    return (run or funcs[method])(problem, **kwargs)
