"""Figures. Every function draws on a given matplotlib Axes (or creates a Figure) and returns it;
notebooks call these, so every figure comes from code in the DAG."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import ListedColormap
from repro.base.files import atomic_path
from repro.engine.viewsheds import visibility_2d
from repro.geodata.metric import load_meta, to_metres

__all__ = [
    "new_figure",
    "order_2d",
    "order_at_height",
    "order_vertical_slice",
    "draw_env_2d",
    "draw_phi_2d",
    "draw_order_2d",
    "draw_buildings_3d",
    "draw_order",
    "draw_coverage_curves",
    "draw_hidden",
    "draw_city",
    "city_figure",
]

OBSTACLE = "#4a9c4a"  # the paper's figures: obstacles green


def new_figure(figsize=None, **kw):
    """A Figure (constrained layout, an Agg canvas) that pyplot does not keep: whoever makes it
    owns it, and a notebook shows it once, as the value of a cell or by ``display``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    kw.setdefault("layout", "constrained")
    fig = Figure(figsize=figsize, **kw)
    FigureCanvasAgg(fig)
    return fig


def order_2d(obstacles, sensors) -> np.ndarray:
    """O_vis on a 2D grid: how many of ``sensors`` see each free cell (obstacles: -1)."""
    count = np.zeros(np.shape(obstacles), dtype=np.int32)
    for s in sensors:
        count += visibility_2d(obstacles, s)
    count[np.asarray(obstacles)] = -1
    return count


def order_at_height(gs, heights, z: float) -> np.ndarray:
    """O_vis on the horizontal plane at height ``z``: sensors x with z > g_x; -1 inside obstacles."""
    count = np.zeros(np.shape(heights), dtype=np.int32)
    for g in gs:
        count += z > np.asarray(g)
    count[np.asarray(heights) >= z] = -1
    return count


def order_vertical_slice(gs, heights, row: int, levels: int = 100, top: float = 1.0):
    """O_vis on the vertical plane through map row ``row``: (levels, N) with z increasing upward
    (row 0 = bottom); -1 inside obstacles. Returns (count, z_centres)."""
    z = (np.arange(levels) + 0.5) * top / levels
    h = np.asarray(heights)[row]
    count = np.zeros((levels, h.size), dtype=np.int32)
    for g in gs:
        count += z[:, None] > np.asarray(g)[row][None, :]
    count[z[:, None] <= h[None, :]] = -1
    return count, z


def draw_env_2d(ax, obstacles, title="environment (2D)"):
    ax.imshow(obstacles, cmap=ListedColormap(["white", OBSTACLE]), interpolation="nearest", vmin=0, vmax=1)
    ax.set_title(title)
    ax.set_xticks([])
    ax.set_yticks([])
    return ax


def draw_phi_2d(ax, obstacles, visible, sensor, title=r"$\phi_x$: visible (blue), hidden (red)"):
    img = np.where(obstacles, 2, np.where(visible, 1, 0))
    ax.imshow(img, cmap=ListedColormap(["#e06060", "#5a8fd8", OBSTACLE]), interpolation="nearest", vmin=0, vmax=2)
    ax.plot(sensor[1], sensor[0], "ko", ms=7)
    ax.set_title(title)
    ax.set_xticks([])
    ax.set_yticks([])
    return ax


def _order_cmap(kmax: int):
    import matplotlib

    blues = matplotlib.colormaps["Blues_r"](np.linspace(0.05, 0.85, kmax + 1))
    blues[0] = (0.85, 0.85, 0.85, 1.0)  # order 0: grey
    return ListedColormap([OBSTACLE] + [tuple(c) for c in blues])


def draw_order(ax, count, kmax: int | None = None, title="order of visibility", extent=None, origin="upper",
               sensors=None):
    """Order of visibility (-1 = obstacle, 0 = unseen, lighter blue = higher order) with a colour bar."""
    kmax = int(count.max()) if kmax is None else kmax
    shown = np.minimum(count, kmax)
    im = ax.imshow(shown, cmap=_order_cmap(kmax), vmin=-1.5, vmax=kmax + 0.5, interpolation="nearest",
                   extent=extent, origin=origin, aspect="auto" if extent is not None else "equal")
    if sensors is not None:
        s = np.asarray(sensors)
        ax.plot(s[:, 1], s[:, 0], "ko", ms=4)
    cb = ax.figure.colorbar(im, ax=ax, ticks=range(-1, kmax + 1), fraction=0.046, pad=0.04)
    cb.ax.set_yticklabels(["obstacle"] + [str(i) if i < kmax else f">={i}" for i in range(kmax + 1)])
    ax.set_title(title)
    return ax


def draw_order_2d(ax, obstacles, count, sensors, kmax=None, title="order of visibility, 3 sensors"):
    draw_order(ax, count, kmax, title, sensors=sensors)
    ax.set_xticks([])
    ax.set_yticks([])
    return ax


def draw_buildings_3d(ax, heights, sensors=None, top: float = 1.0, title="environment (3D)"):
    """Buildings as columns, sensors as black dots with vertical lines (visible behind buildings)."""
    import matplotlib

    h = np.asarray(heights)
    r, c = np.nonzero(h > 0)
    colours = matplotlib.colormaps["Greens"](0.35 + 0.6 * h[r, c] / max(h.max(), 1e-12))
    ax.bar3d(c, r, np.zeros(len(r)), 1, 1, h[r, c], color=colours, shade=True, linewidth=0)
    if sensors is not None and len(sensors):
        s = np.asarray(sensors, dtype=float) + 0.5
        ax.scatter(s[:, 1], s[:, 0], np.zeros(len(s)), c="k", s=12, depthshade=False)
        for rr, cc in s:
            ax.plot([cc, cc], [rr, rr], [0, top], color="k", lw=0.6)
    ax.set_xlim(0, h.shape[1])
    ax.set_ylim(h.shape[0], 0)
    ax.set_zlim(0, top)
    ax.set_title(title)
    return ax


def draw_coverage_curves(ax, coverage, target=None, label="", style="-", orders=None):
    """Order-i coverage (fractions) against the number of sensors, one line per order."""
    cov = np.asarray(coverage)
    n = np.arange(1, len(cov) + 1)
    for i in orders or range(cov.shape[1]):
        ax.plot(n, 100 * cov[:, i], style, label=f"{label} order {i + 1}".strip())
    if target is not None:
        ax.axhline(100 * target, color="grey", lw=0.8, ls=":")
    ax.set_xlabel("sensors placed")
    ax.set_ylabel("coverage (% of free volume)")
    ax.set_ylim(0, 101)
    ax.legend(fontsize=8)
    return ax


def draw_hidden(ax, heights, ceiling_psi1, top: float = 1.0, title="free space no street sensor sees"):
    """Depth of the free space above each column that no candidate sees (red), over the buildings."""
    h = np.asarray(heights)
    hidden = np.asarray(ceiling_psi1, dtype=float) - h
    show = np.ma.masked_where(hidden <= 1e-7, hidden)
    ax.imshow(h > 0, cmap=ListedColormap(["white", OBSTACLE]), interpolation="nearest", alpha=0.5)
    im = ax.imshow(show, cmap="Reds", interpolation="nearest", vmin=0, vmax=top)
    ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="hidden height above the column")
    ax.set_title(title)
    ax.set_xticks([])
    ax.set_yticks([])
    return ax


def draw_city(ax, heights_m, meta, sensors, band=None, title="", band_label="order-3 coverage of each column"):
    """A metric map in its CRS: buildings shaded by height (metres), ``band`` (a coverage band of
    ``repro coverage --raster``, fractions in [0, 1], NaN on full columns) under them if given,
    and ``sensors`` ((n, 2) rows, cols in placement order) numbered. Axes in the CRS's metres."""
    a, _, c, _, e, f = meta.transform
    rows, cols = np.shape(heights_m)
    extent = (c, c + a * cols, f + e * rows, f)
    h = np.asarray(heights_m, dtype=float)
    if band is not None:
        im = ax.imshow(np.where(h > 0, np.nan, band), cmap="viridis", vmin=0, vmax=1, extent=extent,
                       interpolation="nearest")
        ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label=band_label)
    shade = np.ma.masked_where(h <= 0, h)
    from matplotlib.colors import LinearSegmentedColormap

    roofs = LinearSegmentedColormap.from_list("roofs", ["#c8c8c8", "#101010"])  # low roofs stay visible on white
    im2 = ax.imshow(shade, cmap=roofs, vmin=0, vmax=max(float(h.max()), 1.0), extent=extent, interpolation="nearest")
    if band is None:
        ax.figure.colorbar(im2, ax=ax, fraction=0.046, pad=0.04, label="building height (m)")
    s = np.asarray(sensors).reshape(-1, 2)
    xs, ys = c + a * (s[:, 1] + 0.5), f + e * (s[:, 0] + 0.5)
    ax.scatter(xs, ys, s=28, c="#d62728", edgecolors="white", linewidths=0.8, zorder=3)
    for i, (x, y) in enumerate(zip(xs, ys), 1):
        ax.annotate(str(i), (x, y), xytext=(3, 3), textcoords="offset points", fontsize=7, color="#d62728")
    ax.set_xlabel(f"x (m, {meta.crs or 'map CRS'})")
    ax.set_ylabel("y (m)")
    ax.set_title(title, fontsize=10)
    ax.ticklabel_format(useOffset=False, style="plain")
    return ax


def city_figure(heights_path, sensors_path, raster_path, out_path, k: int = 3):
    """The README's figure of a real neighbourhood: the sensors over the buildings, and the
    order-k coverage band of the coverage GeoTIFF under them. Written atomically (PNG)."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import rasterio


    h = np.load(heights_path)
    meta = load_meta(heights_path, h.shape)
    res = json.loads(open(sensors_path).read())
    with rasterio.open(raster_path) as src:
        band = src.read(k)
    hm = to_metres(h.astype(np.float64), meta)
    n = len(res["sensors"])
    cov = res["coverage"][-1][k - 1] if n else 0.0
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.4), constrained_layout=True)
    draw_city(axes[0], hm, meta, res["sensors"], title=f"{n} sensors (placement order) over the buildings")
    draw_city(axes[1], hm, meta, res["sensors"], band=band,
              title=f"order-{k} coverage {100 * cov:.1f}% of the free volume", band_label=f"seen by >= {k} sensors")
    src_note = f"{meta.source.get('file', '')}; {meta.attribution}".strip("; ")
    fig.suptitle(f"{h.shape[0]} x {h.shape[1]} cells at {meta.cell_m:g} m, top {meta.top_m:g} m, mount "
                 f"{res.get('metric', {}).get('mount_m', 0):g} m  |  {src_note}", fontsize=9)
    with atomic_path(out_path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return out_path
