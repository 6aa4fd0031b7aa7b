"""The result of a simulation: a typed trajectory with one array layout.

Layout: every time series is an array whose first axis is time (``K`` samples,
``t`` of shape ``(K,)``); vectors per sample run along the second axis. Units
are SI; joint quantities are in the model's joint unit (rad for the complex
model, m for the control-oriented model), actuator values in N m or N.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .status import Status
from .units import csv_header, provenance, split_csv_header

__all__ = ["Trajectory", "read_columns_csv", "write_columns_csv"]

#: units of the trajectory's fixed-unit series (the rest come from ``units``)
_FIXED_UNITS = {"t": "s", "time": "s", "cm_position": "m", "cm_velocity": "m/s",
                "heading": "rad", "forward_velocity": "m/s", "link_x": "m", "link_y": "m",
                "link_angles": "rad", "power": "W", "cm_x": "m", "cm_y": "m",
                "cm_vx": "m/s", "cm_vy": "m/s"}


def write_columns_csv(path, cols: dict, units: dict | None = None) -> Path:
    """Write equal-length named columns as a CSV file with a header row.

    Args:
        path: the file to write.
        cols: column name -> (K,) array, all of the same length.
        units: column name -> unit; a column with a unit is headed ``name [unit]``
            (e.g. ``p_x [m]``), one without by its bare name.
    """
    import csv

    path = Path(path)
    units = units or {}
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([csv_header(name, units.get(name)) for name in cols])
        w.writerows(np.column_stack(list(cols.values())).tolist())
    return path


def read_columns_csv(path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Read a file of :func:`write_columns_csv`: ``(columns, units)`` by bare name;
    leading ``#`` lines (the status of a partial trajectory) are skipped.

    Args:
        path: the CSV file.
    """
    import csv

    with Path(path).open(newline="") as fh:
        lines = [line for line in fh if not line.startswith("#")]   # a partial file's status
    header = next(csv.reader(lines[:1]))
    data = np.loadtxt(lines[1:], delimiter=",", ndmin=2)
    names, units = zip(*(split_csv_header(h) for h in header))
    return ({n: data[:, i] for i, n in enumerate(names)},
            {n: u for n, u in zip(names, units) if u})


@dataclass(frozen=True, eq=False, repr=False)   # its own __repr__ (compact)
class Trajectory:
    """A simulated trajectory.

    Attributes:
        model: model name.
        t: sample times [s], shape (K,).
        x: states, shape (K, n_x), columns named by ``state_names``.
        u: actuator torques [N m] or forces [N], shape (K, N-1).
        state_names: names of the columns of ``x``.
        cm_position: CM position in the global frame [m], (K, 2).
        cm_velocity: CM velocity in the global frame [m/s], (K, 2).
        heading: orientation [rad] (mean link angle for the complex model), (K,).
        forward_velocity: CM velocity along the heading [m/s], (K,).
        link_x, link_y: link centres in the global frame [m], (K, N).
        link_angles: link angles [rad], (K, N).
        joint_coordinates: phi [rad or m], (K, N-1).
        joint_velocities: phi_dot [rad/s or m/s], (K, N-1).
        power: mechanical actuator power ``sum_i u_i phi_dot_i`` [W], (K,).
        params: numeric model parameters used.
        param_names: their names.
        solver_stats: integrator statistics summed over segments.
        settings: the resolved settings (gait, controller, tolerances, ...).
        status: :class:`~snakeocp.status.Status` of the run (``SUCCESS``, or
            ``INTEGRATOR_FAILED`` / ``INTERRUPTED`` when it stopped early; the
            arrays then hold what was computed up to that point). A ``str`` too:
            ``"success"``.
        message: why the run stopped early, in words (empty on success).
        units: the unit of every state and coefficient by name, and of
            ``joint_coordinates``, ``joint_velocities`` and ``actuator``
            (:func:`snakeocp.units.trajectory_units`); the exports write them.
    """

    model: str
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    state_names: tuple[str, ...]
    cm_position: np.ndarray
    cm_velocity: np.ndarray
    heading: np.ndarray
    forward_velocity: np.ndarray
    link_x: np.ndarray
    link_y: np.ndarray
    link_angles: np.ndarray
    joint_coordinates: np.ndarray
    joint_velocities: np.ndarray
    power: np.ndarray
    params: np.ndarray
    param_names: tuple[str, ...]
    solver_stats: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)
    status: Status = Status.SUCCESS
    message: str = ""
    units: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        k = self.t.size
        span = f"t=[{self.t[0]:.6g}, {self.t[-1]:.6g}] s, {k} samples" if k else "no samples"
        end = ""
        if k:
            px, py = self.cm_position[-1]
            end = f", final cm_position=({px:.6g}, {py:.6g}) m"
        why = ""
        if self.message:
            why = f", message={self.message[:80] + ('...' if len(self.message) > 80 else '')!r}"
        return (f"Trajectory(model={self.model!r}, status={str(self.status)!r}, {span}, "
                f"n_x={self.x.shape[1] if self.x.ndim == 2 else 0}{end}{why})")

    @property
    def success(self) -> bool:
        return self.status.ok

    @property
    def final_time(self) -> float:
        return float(self.t[-1])

    @classmethod
    def from_outputs(cls, model, t, x, u, outputs: dict, params, **fields) -> Trajectory:
        """A trajectory of ``model`` from its named outputs along the samples.

        Args:
            model: the :class:`~snakeocp.models.Model` that ran.
            t: sample times (K,) [s].
            x: states (K, n_x).
            u: actuator values (K, N-1).
            outputs: ``model.evaluate_outputs(x, u, params)``.
            params: the coefficient vector the run used.
            **fields: the other fields (``settings``, ``status``, ``message``,
                ``solver_stats``, ``units``).
        """
        t = np.asarray(t, dtype=float)
        k, n = t.size, model.n_links

        def col(name, width):
            return np.asarray(outputs[name], dtype=float).reshape(k, width)

        return cls(
            model=model.name, t=t, x=x, u=np.asarray(u, dtype=float).reshape(k, n - 1),
            state_names=model.state_names,
            cm_position=col("cm_position", 2), cm_velocity=col("cm_velocity", 2),
            heading=col("heading", 1)[:, 0], forward_velocity=col("forward_velocity", 1)[:, 0],
            link_x=col("link_x", n), link_y=col("link_y", n), link_angles=col("link_angles", n),
            joint_coordinates=col("joint_coordinates", n - 1),
            joint_velocities=col("joint_velocities", n - 1),
            power=col("power", 1)[:, 0], params=params, param_names=model.param_names,
            **fields)

    def window_mask(self, window: tuple[float, float]) -> np.ndarray:
        """Boolean mask of the samples in ``window`` (ends included, 1e-12 s slack).

        Args:
            window: ``(t_start, t_end)`` [s], holding at least two samples.
        """
        a, b = window
        if not b > a:
            raise ValueError(f"window must satisfy t_end > t_start, got {window}")
        mask = (self.t >= a - 1e-12) & (self.t <= b + 1e-12)
        if mask.sum() < 2:
            raise ValueError(f"window [{a}, {b}] s holds fewer than two samples of the "
                             f"trajectory (t in [{self.t[0]}, {self.t[-1]}] s)")
        return mask

    def time_average(self, values: np.ndarray, window: tuple[float, float]) -> float:
        """Trapezoidal time average of a (K,) series over ``window``.

        Args:
            values: the series, one value per sample.
            window: ``(t_start, t_end)`` [s].
        """
        m = self.window_mask(window)
        t, y = self.t[m], np.asarray(values)[m]
        return float(np.trapezoid(y, t) / (t[-1] - t[0]))

    def mean_forward_velocity(self, window: tuple[float, float]) -> float:
        """Mean CM speed along the heading over ``window`` [m/s].

        Args:
            window: ``(t_start, t_end)`` [s].
        """
        return self.time_average(self.forward_velocity, window)

    @property
    def absolute_power(self) -> np.ndarray:
        """``sum_i |u_i phi_dot_i|`` [W], (K,): the power with no regeneration."""
        return np.sum(np.abs(self.u * self.joint_velocities), axis=1)

    def mean_power(self, window: tuple[float, float], absolute: bool = False) -> float:
        """Mean actuator power [W].

        Args:
            window: ``(t_start, t_end)`` [s].
            absolute: use ``sum |u_i phi_dot_i|`` (no regeneration) instead of the
                signed power.
        """
        return self.time_average(self.absolute_power if absolute else self.power, window)

    def heading_change(self, window: tuple[float, float]) -> float:
        """Change of heading between the two ends of ``window`` [rad], each end
        averaged over the gait period before it when ``settings`` has the period.

        Args:
            window: ``(t_start, t_end)`` [s].
        """
        m = self.window_mask(window)
        idx = np.flatnonzero(m)
        period = self.settings.get("gait", {}).get("frequency")
        h = self.heading
        if period:
            span = 2 * np.pi / period

            def avg_at(k):
                sel = (self.t <= self.t[k] + 1e-12) & (self.t >= self.t[k] - span - 1e-12)
                return h[sel].mean()
            return float(avg_at(idx[-1]) - avg_at(idx[0]))
        return float(h[idx[-1]] - h[idx[0]])

    # ------------------------------------------------------------------ export
    def columns(self) -> dict[str, np.ndarray]:
        """Flat named columns (one per scalar series), for tables."""
        cols = {"t": self.t}
        for i, name in enumerate(self.state_names):
            cols[name] = self.x[:, i]
        cols["cm_x"], cols["cm_y"] = self.cm_position[:, 0], self.cm_position[:, 1]
        cols["cm_vx"], cols["cm_vy"] = self.cm_velocity[:, 0], self.cm_velocity[:, 1]
        cols["heading"] = self.heading
        cols["forward_velocity"] = self.forward_velocity
        for i in range(self.u.shape[1]):
            cols[f"actuator{i + 1}"] = self.u[:, i]
        cols["power"] = self.power
        return cols

    def column_units(self) -> dict[str, str]:
        """The unit of each of :meth:`columns` that has one."""
        units = dict(_FIXED_UNITS)
        units.update((n, self.units[n]) for n in self.state_names if n in self.units)
        if "actuator" in self.units:
            units.update((f"actuator{i + 1}", self.units["actuator"])
                         for i in range(self.u.shape[1]))
        return units

    def to_csv(self, path) -> Path:
        """Write :meth:`columns` as a CSV file whose header gives each column's unit,
        ``t [s], theta1 [rad], ..., p_x [m], ..., power [W]`` (read it back with
        :func:`read_columns_csv`, or ``pandas.read_csv``).

        Args:
            path: the file to write.
        """
        return write_columns_csv(path, self.columns(), self.column_units())

    def to_xarray(self):
        import xarray as xr

        n = self.link_x.shape[1]
        coords = {"time": self.t, "state": list(self.state_names),
                  "link": np.arange(1, n + 1), "joint": np.arange(1, n),
                  "axis": ["x", "y"], "param": list(self.param_names)}
        data = {
            "x": (("time", "state"), self.x),
            "actuator": (("time", "joint"), self.u),
            "cm_position": (("time", "axis"), self.cm_position),
            "cm_velocity": (("time", "axis"), self.cm_velocity),
            "heading": (("time",), self.heading),
            "forward_velocity": (("time",), self.forward_velocity),
            "link_x": (("time", "link"), self.link_x),
            "link_y": (("time", "link"), self.link_y),
            "link_angles": (("time", "link"), self.link_angles),
            "joint_coordinates": (("time", "joint"), self.joint_coordinates),
            "joint_velocities": (("time", "joint"), self.joint_velocities),
            "power": (("time",), self.power),
            "params": (("param",), self.params),
        }
        ds = xr.Dataset(data, coords=coords)
        self._label(ds)
        ds.attrs.update(model=self.model, status=str(self.status), message=self.message,
                        settings=json.dumps(self.settings),
                        solver_stats=json.dumps(self.solver_stats))
        return ds

    def _label(self, ds) -> None:
        """Units (and, for the mixed-unit ``x`` and ``params``, one unit per entry)."""
        for k, unit in _FIXED_UNITS.items():
            if k in ds.variables:
                ds[k].attrs["units"] = unit
        for k in ("joint_coordinates", "joint_velocities", "actuator"):
            if k in self.units:
                ds[k].attrs["units"] = self.units[k]
        for var, dim, names in (("x", "state", self.state_names),
                                ("params", "param", self.param_names)):
            if names and all(n in self.units for n in names):
                per_entry = [self.units[n] for n in names]
                ds.coords[f"{dim}_units"] = ((dim,), per_entry)
                ds[var].attrs["units"] = (per_entry[0] if len(set(per_entry)) == 1
                                          else ", ".join(per_entry))
                ds[var].attrs["units_per_entry"] = f"{dim}_units"
        for k in ("state", "param", "axis"):
            ds[k].attrs["long_name"] = {"state": "state name", "param": "coefficient name",
                                        "axis": "global axis"}[k]
        for k, unit in (("link", "1"), ("joint", "1")):
            ds[k].attrs.update(units=unit, long_name=f"{k} number")

    def to_netcdf(self, path, *, command: str | None = None) -> Path:
        """Write a labelled netCDF file (scipy backend, no C library needed).

        Every variable carries ``units`` (``x`` and ``params`` hold entries of
        different units: their ``units`` lists one per entry, comma-separated, and
        the coordinates ``state_units`` / ``param_units`` give them by entry); the
        file says ``Conventions = "CF-1.8"`` and records the package and CasADi
        versions, the date and the command that made it
        (:func:`snakeocp.units.provenance`).

        Args:
            path: the file to write.
            command: the command line to record (default: this process's, when it
                is one).
        """
        path = Path(path)
        ds = self.to_xarray()
        ds.attrs.update(Conventions="CF-1.8",
                        title=f"snakeocp trajectory of the {self.model} model",
                        **provenance(command))
        ds.to_netcdf(path, engine="scipy")
        return path
