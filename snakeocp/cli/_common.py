"""Helpers shared by the sub-commands: JSON on stdout, messages on stderr."""

from __future__ import annotations

import contextlib
import json
import math
import sys
import warnings
from typing import Any

from .._json import to_jsonable
from ._output import atomic_write, partial_path

__all__ = ["emit_json", "info", "to_jsonable", "add_json_flag", "model_params",
           "pick_rad_or_deg", "Progress", "given", "declared_model", "joint_value", "set_progress",
           "warn", "warn_all", "run_warnings", "collect_warnings", "check_validity",
           "record_resolved", "IterationLog"]

#: whether progress bars may be drawn at all (``--no-progress`` turns them off)
_PROGRESS = {"on": True}

#: the warnings of the command being run, as :meth:`EnvelopeWarning.as_dict` records
_WARNINGS: list[dict] = []


def set_progress(on: bool) -> None:
    """Allow (True) or forbid (False, ``--no-progress``) progress bars in this process.

    Args:
        on: the switch.
    """
    _PROGRESS["on"] = bool(on)


def emit_json(obj) -> None:
    """Print one JSON object on stdout; a dict gets the run's ``warnings`` list
    (:func:`warn`), empty when there were none.

    Args:
        obj: the object (a dict for every command's result).
    """
    if isinstance(obj, dict) and "warnings" not in obj:
        obj = {**obj, "warnings": run_warnings()}
    sys.stdout.write(json.dumps(to_jsonable(obj)) + "\n")
    sys.stdout.flush()


def warn(finding) -> None:
    """Report one warning of the run: ``warning: ...`` on stderr, and a record in
    the JSON's ``warnings`` (``{quantity, value, range, unit, message}``, see
    :mod:`snakeocp.validity`; a plain message has nulls). A repeat is dropped.

    Args:
        finding: an :class:`~snakeocp.validity.EnvelopeWarning`, another warning or
            a message.
    """
    record = (finding.as_dict() if hasattr(finding, "as_dict") else
              {"quantity": None, "value": None, "range": None, "unit": "",
               "message": str(finding)})
    if record in _WARNINGS:
        return
    _WARNINGS.append(record)
    info(f"warning: {record['message']}")


def warn_all(findings) -> list:
    """:func:`warn` each finding; returns them.

    Args:
        findings: the warnings (e.g. from :func:`snakeocp.validity.check_trajectory`).
    """
    findings = list(findings)
    for f in findings:
        warn(f)
    return findings


def check_validity(model, traj=None, *, gait=None, params=None, motion=None,
                   scheduled: bool = False, what: str = "the run") -> list:
    """Warn (:func:`warn`) where a run leaves the range its model was derived for
    (:mod:`snakeocp.validity`); returns the findings. With a gait schedule in use
    its envelope, checked where the schedule is applied, takes precedence and the
    model's own range is not checked.

    Args:
        model: the model run.
        traj: the trajectory (its joint coordinates are checked), or None.
        gait: a gait whose reference motion is checked (without ``traj``).
        params: the coefficients (with ``gait`` or ``motion``).
        motion: joint coordinates, shape (K, N-1), to check (without ``traj``).
        scheduled: a gait schedule is in use.
        what: what ``motion`` is, for the message.
    """
    from .. import validity

    if scheduled:
        return []
    if traj is not None:
        return warn_all(validity.check_trajectory(model, traj))
    if motion is not None:
        return warn_all(validity.check_motion(model, motion, params, what=what))
    return warn_all(validity.check_gait(model, gait, params))


def record_resolved(args, **values) -> None:
    """Record values the command decided for options left unset (keyword: the
    option's destination, ``power_budget``), so that the settings file written
    beside the result holds every resolved value and a rerun after a default
    changes gives the same run (:func:`snakeocp.cli._settings.write_settings`);
    None values are skipped, options that were given are never replaced.

    Args:
        args: the parsed command line (``resolved_settings`` is updated).
        **values: destination -> value.
    """
    rec = dict(getattr(args, "resolved_settings", {}))
    rec.update({k.replace("_", "-"): v for k, v in values.items() if v is not None})
    args.resolved_settings = rec


def run_warnings() -> list[dict]:
    """The warnings reported so far in this run (a copy)."""
    return [dict(w) for w in _WARNINGS]


@contextlib.contextmanager
def collect_warnings():
    """Run a command: the list of warnings starts empty, and every warning that
    is issued through :mod:`warnings` inside the block as a ``UserWarning``
    (snakeocp's envelope, gain and coefficient warnings) is reported by
    :func:`warn` instead of Python's default display; other categories
    (deprecations, numerical RuntimeWarnings) are shown as usual."""
    from ..validity import EnvelopeWarning

    _WARNINGS.clear()
    with warnings.catch_warnings():
        shown = warnings.showwarning
        warnings.simplefilter("always", EnvelopeWarning)

        def show(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, UserWarning):
                warn(message)
            else:
                shown(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        yield


def info(msg: str) -> None:
    """Print a message for a person on stderr.

    Args:
        msg: the message.
    """
    print(msg, file=sys.stderr, flush=True)


def write_run_result(res, out: dict, path) -> None:
    """Write a run's result to ``--out`` and warn when the run failed.

    A failed run goes beside the asked name (:func:`partial_path`), never under it;
    the file written is recorded in ``out`` as ``output_file`` or ``partial_file``.

    Args:
        res: the run's result, with ``success``, ``message`` and ``to_csv(path)``.
        out: the JSON summary of the run, updated in place.
        path: the asked output file, or None to write nothing.
    """
    if path:
        target = path if res.success else partial_path(path)
        with atomic_write(target) as tmp:
            res.to_csv(tmp)
        out["output_file" if res.success else "partial_file"] = str(target)
        info(f"wrote {target}" + ("" if res.success else " (the run failed: partial result)"))
    if not res.success:
        warn(res.message)


def add_json_flag(parser) -> None:
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object (SI units) on stdout")


def given(args, dest: str) -> bool:
    """True if the option ``dest`` was set on the command line or in the ``--config`` file.

    Args:
        args: the parsed arguments.
        dest: the option's destination (``"links"``).
    """
    return dest in getattr(args, "given_options", ())


def model_params(model: str, n_links: int, path=None, *, links_given: bool | None = None):
    """The coefficients of ``model``: the file at ``path`` if given, else the paper's.

    Args:
        model: the model's name.
        n_links: N (the file's ``n_links`` takes precedence unless ``links_given``).
        path: a coefficient file, or None.
        links_given: N was given explicitly (``--links``): a file with another
            ``n_links`` is an error naming both (None: not known, taken as not given).
    """
    if path:
        from ..coefficients import load_params
        return load_params(path, model, n_links=n_links,
                           required_n_links=n_links if links_given else None)
    from ..params import paper_params
    return paper_params(model, n_links)


def declared_model(model: str):
    """A two-link build of ``model`` (built once per process): what the model
    declares (e.g. its joint layout ``joint``) at the cost of the smallest graph,
    before the command builds the one it runs.

    Args:
        model: a model name.
    """
    from ..models import cached_model
    return cached_model(model, 2)


def joint_value(deg, value, default, *, model: str, option: str):
    """A joint quantity (amplitude, offset) given in the model's joint unit or, for a
    model whose joints are angles, in degrees (converted to rad); else ``default``.

    Args:
        deg: the value of ``--{option}-deg`` (None if not given).
        value: the value of ``--{option}`` in the joint unit (None if not given).
        default: the value when neither is given.
        model: the model's name; degrees are refused unless its joints are angles.
        option: the option's name without dashes, for the messages.
    """
    from ..models import joint_layout
    joint = joint_layout(model)              # without building or reading a model
    if deg is not None and not joint.is_angle:
        raise ValueError(f"--{option}-deg: the {model} model's joint coordinates are in "
                         f"{joint.unit}, not an angle; give --{option} in {joint.unit}")
    return pick_rad_or_deg(deg, value, default,
                           conflict=f"give --{option} or --{option}-deg, not both")


def pick_rad_or_deg(deg, rad, default, *,
                    conflict: str = "give the value in radians or in degrees, not both"):
    """The value given in degrees (converted) or in radians, else ``default``; both given
    is a ValueError with the message ``conflict``."""
    if deg is not None and rad is not None:
        raise ValueError(conflict)
    return math.radians(deg) if deg is not None else rad if rad is not None else default


class IterationLog:
    """IPOPT's progress as lines on stderr (a log, not a bar: also when stderr is a
    file), for :func:`snakeocp.progress.iteration_progress`: the start, then at
    most one line every ``every`` seconds, ``LABEL: IPOPT iteration K: objective
    F, constraint violation V``; nothing with ``--no-progress``.

    Args:
        label: what is being solved.
        every: the least time between two lines [s].
    """

    def __init__(self, label: str, every: float = 2.0):
        import time
        self.label, self.every, self._time = label, float(every), time
        self._last: float | None = None

    def __call__(self, iteration: int, objective: float, violation: float) -> None:
        now = self._time.perf_counter()
        if not _PROGRESS["on"] or (self._last is not None and now - self._last < self.every):
            return
        self._last = now
        info(f"{self.label}: IPOPT iteration {iteration}: objective {objective:.6e}, "
             f"constraint violation {violation:.2e}")


class Progress:
    """A progress bar on stderr (tqdm) with the time elapsed and left, drawn only
    when stderr is a terminal (a log or a pipe gets no bar fragments) and
    ``--no-progress`` was not given. Called as ``progress(done, total)``.

    Args:
        label: what is progressing.
        enabled: False: never draw.
    """

    def __init__(self, label: str, enabled: bool = True):
        isatty = getattr(sys.stderr, "isatty", None)
        self.label = label
        self.enabled = bool(enabled and _PROGRESS["on"] and isatty is not None and isatty())
        self._bar: Any = None             # the tqdm bar, made at the first call

    def __call__(self, done: float, total: float) -> None:
        if not self.enabled or total <= 0:
            return
        if self._bar is None:
            from tqdm import tqdm
            self._bar = tqdm(total=float(total), desc=self.label, file=sys.stderr,
                             leave=True, dynamic_ncols=True,
                             bar_format="{desc} {percentage:5.1f}%|{bar}| "
                                        "elapsed {elapsed}, left {remaining}")
        self._bar.n = min(max(float(done), 0.0), float(total))
        self._bar.refresh()
        if done >= total:
            self.close()

    def close(self) -> None:
        """End the bar (a finished bar ends itself)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
