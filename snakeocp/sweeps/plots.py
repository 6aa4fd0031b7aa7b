"""Figures of sweep results: metric heat maps and the speed-power Pareto front.

Both take the labelled dataset of :func:`~snakeocp.sweeps.results_dataset`
(``run.dataset``, or ``xarray.open_dataset`` of the ``--netcdf`` file). Failed
and pending points are left out (blank cells).
"""

from __future__ import annotations

import json

import numpy as np

from ..plotting import styled
from .evaluate import METRIC_UNITS, METRICS

__all__ = ["heatmap", "speed_power_scatter", "pareto_front", "check_heatmap_axes",
           "cell_edges"]

_LABELS = {"mean_forward_velocity": "mean forward velocity", "mean_power": "mean power",
           "mean_absolute_power": "mean absolute power",
           "cost_of_transport": "cost of transport",
           "specific_cost_of_transport": "specific cost of transport",
           "turning_rate": "turning rate",
           "steady_change": "period-to-period change", "steady_state": "steady state",
           "max_abs_actuator": "max |actuator|"}


#: swept names that may be given with a ``_deg`` suffix (plotted in degrees)
_DEG_AXES = ("alpha", "omega", "beta", "offset")
#: SI units an axis in degrees converts from, and the unit it is labelled in
_DEG_UNITS = {"rad": "deg", "rad/s": "deg/s"}


def _axis(swept, name: str) -> str:
    """The swept parameter ``name`` refers to: itself, or for ``alpha_deg`` and
    the like the swept ``alpha`` (the same axis shown in degrees)."""
    if name in swept:
        return name
    base = name[:-4] if name.endswith("_deg") else None
    if base in _DEG_AXES and base in swept:
        return base
    raise ValueError(f"{name!r} is not swept; swept: {', '.join(swept)}")


def _check_metric_and_axes(swept, metric: str, x: str, y: str) -> None:
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}; metrics: {', '.join(METRICS)}")
    for name in (x, y):
        _axis(swept, name)


def check_heatmap_axes(spec, metric: str, x: str, y: str) -> None:
    """Raise ValueError unless ``metric`` is a metric and ``x``, ``y`` are two
    different swept parameters.

    Args:
        spec: the :class:`~snakeocp.sweeps.SweepSpec`.
        metric: a name of :data:`~snakeocp.sweeps.METRICS`.
        x, y: the parameters on the horizontal and vertical axes.
    """
    _check_metric_and_axes(spec.swept, metric, x, y)
    if _axis(spec.swept, x) == _axis(spec.swept, y):
        raise ValueError("the heat map needs two different parameters")


def _label(ds, name, unit=None):
    unit = ds[name].attrs.get("units", "") if unit is None else unit
    return f"{_LABELS.get(name, name)} [{unit}]" if unit else _LABELS.get(name, name)


def _in_degrees(ds, base: str, name: str):
    """``(factor, unit)`` of the axis ``name`` of the swept ``base``: degrees
    for a ``_deg`` name of an angular parameter, else its own unit."""
    unit = ds[base].attrs.get("units", "")
    if name != base and unit in _DEG_UNITS:
        return 180.0 / np.pi, _DEG_UNITS[unit]
    return 1.0, unit


def cell_edges(values) -> np.ndarray:
    """Edges of the heat-map cells centred on the grid ``values``.

    Inner edges are the midpoints between neighbouring values; the outer ones
    lie half a spacing beyond the first and last value. A single value gets a
    cell of width 10 % of its magnitude (1 when it is 0).

    Args:
        values: the grid values along one axis, in increasing or decreasing order.
    """
    v = np.asarray(values, dtype=float).ravel()
    if v.size == 0:
        raise ValueError("a heat-map axis needs at least one value")
    if v.size == 1:
        half = 0.05 * abs(v[0]) if v[0] != 0 else 0.5
        return np.array([v[0] - half, v[0] + half])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate(([v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]))


def _flat(ds, *names):
    ok = (ds.status == "ok")
    arrays = [ds[n].broadcast_like(ds.status) for n in names]
    mask = ok.values.ravel()
    return [np.asarray(a.values, dtype=float).ravel()[mask] for a in arrays]


@styled
def heatmap(ds, metric: str, x: str, y: str, *, ax=None, bins: int = 12, cmap="viridis"):
    """Heat map of ``metric`` over the swept parameters ``x`` and ``y``.

    With both on the grid, each cell is one grid pair, the metric averaged over
    every other swept dimension (the title says so); its edges are the midpoints
    between grid values, half a spacing beyond the ends (:func:`cell_edges`).
    With a random parameter, the samples are binned into ``bins x bins`` cells
    holding the mean. Returns the axes.

    Args:
        ds: the labelled results (:func:`~snakeocp.sweeps.results_dataset`).
        metric: a name of :data:`~snakeocp.sweeps.METRICS`.
        x, y: swept parameters on the horizontal and vertical axes; ``alpha_deg``
            (``omega_deg``, ...) names the swept ``alpha`` shown in degrees.
        ax: matplotlib axes to draw on (default: a new figure).
        bins: bins per axis for a random parameter.
        cmap: the colour map.
    """
    import matplotlib.pyplot as plt

    spec = json.loads(ds.attrs["spec"])
    swept = list(spec["grid"]) + list(spec["random"])
    _check_metric_and_axes(swept, metric, x, y)
    (xname, yname), x, y = (x, y), _axis(swept, x), _axis(swept, y)
    (xf, xunit), (yf, yunit) = _in_degrees(ds, x, xname), _in_degrees(ds, y, yname)
    if ax is None:
        _, ax = plt.subplots(figsize=(5, 4))
    values = ds[metric].astype(float).where(ds.status == "ok")
    note = ""
    if x in ds.dims and y in ds.dims:
        others = [d for d in values.dims if d not in (x, y)]
        if others:
            note = f" (mean over {', '.join(others)})"
        grid = values.mean(dim=others) if others else values
        grid = grid.transpose(y, x)
        mesh = ax.pcolormesh(cell_edges(xf * ds[x].values), cell_edges(yf * ds[y].values),
                             grid.values, cmap=cmap, shading="flat")
    else:
        xv, yv, mv = _flat(ds, x, y, metric)
        xv, yv = xf * xv, yf * yv
        keep = np.isfinite(mv)
        xv, yv, mv = xv[keep], yv[keep], mv[keep]
        if mv.size == 0:
            raise ValueError(f"no finished point has a finite {metric}")
        xe = np.linspace(xv.min(), xv.max(), bins + 1) if np.ptp(xv) > 0 else \
            np.array([xv[0] - 0.5, xv[0] + 0.5])
        ye = np.linspace(yv.min(), yv.max(), bins + 1) if np.ptp(yv) > 0 else \
            np.array([yv[0] - 0.5, yv[0] + 0.5])
        total, _, _ = np.histogram2d(xv, yv, bins=[xe, ye], weights=mv)
        count, _, _ = np.histogram2d(xv, yv, bins=[xe, ye])
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(count > 0, total / count, np.nan)
        mesh = ax.pcolormesh(xe, ye, mean.T, cmap=cmap)
        note = f" (mean per bin, {mv.size} samples)"
    cbar = ax.figure.colorbar(mesh, ax=ax)
    cbar.set_label(f"{_LABELS.get(metric, metric)} [{METRIC_UNITS[metric]}]")
    ax.set_xlabel(_label(ds, x, xunit))
    ax.set_ylabel(_label(ds, y, yunit))
    ax.set_title(f"{ds.attrs.get('model', '')} model{note}", fontsize=9)
    return ax


def pareto_front(speed, power) -> np.ndarray:
    """Indices of the points no other point beats in both faster and cheaper.

    A point is on the front when no other point has ``speed >=`` and ``power <=``
    with at least one strict. Non-finite entries are never on it. The indices
    are sorted by increasing power.

    Args:
        speed: mean forward velocities [m/s], one per point (any shape, flattened).
        power: mean powers [W], the same number of points.
    """
    speed = np.asarray(speed, dtype=float).ravel()
    power = np.asarray(power, dtype=float).ravel()
    if speed.shape != power.shape:
        raise ValueError("speed and power must have the same number of points")
    idx = np.flatnonzero(np.isfinite(speed) & np.isfinite(power))
    order = idx[np.lexsort((-speed[idx], power[idx]))]   # power up, then speed down
    front, best = [], -np.inf
    for i in order:
        if speed[i] > best:
            front.append(i)
            best = speed[i]
    return np.array(front, dtype=int)


@styled
def speed_power_scatter(ds, *, speed: str = "mean_forward_velocity",
                        power: str = "mean_absolute_power", color: str | None = None,
                        ax=None):
    """Scatter of mean power against mean forward velocity with the Pareto front.

    Returns the axes.

    Args:
        ds: the labelled results (:func:`~snakeocp.sweeps.results_dataset`).
        speed: the metric on the vertical axis.
        power: the metric on the horizontal axis.
        color: a swept parameter or metric to colour the points by (None: one colour).
        ax: matplotlib axes to draw on (default: a new figure).
    """
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(5, 4))
    names = [speed, power] + ([color] if color else [])
    cols = _flat(ds, *names)
    s, p = cols[0], cols[1]
    if s.size == 0:
        raise ValueError("no finished point to plot")
    kw = {}
    if color:
        kw = {"c": cols[2], "cmap": "viridis"}
    sc = ax.scatter(p, s, s=12, alpha=0.7, **kw, label="sweep points")
    if color:
        ax.figure.colorbar(sc, ax=ax).set_label(_label(ds, color))
    front = pareto_front(s, p)
    ax.plot(p[front], s[front], "-o", color="tab:red", ms=4, lw=1.2, label="Pareto front")
    ax.set_xlabel(_label(ds, power))
    ax.set_ylabel(_label(ds, speed))
    ax.legend(loc="lower right")
    ax.set_title(f"{ds.attrs.get('model', '')} model: speed against power", fontsize=9)
    return ax
