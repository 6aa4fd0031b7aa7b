"""Paths to follow: straight lines and waypoint paths of straight segments.

A path is a list of waypoints ``P_0 .. P_{M-1}`` (M >= 2, consecutive points
distinct). Segment ``k`` runs from ``P_k`` to ``P_{k+1}`` with path angle
``gamma_k = atan2(P_{k+1} - P_k)``; for a CM position ``p`` its signed
cross-track error is the normal component ::

    e = -(p_x - x_k) sin gamma_k + (p_y - y_k) cos gamma_k          (P1)

(positive to the left of the direction of travel; ``e = p_y`` for the x axis).
The robot switches from segment ``k`` to ``k + 1`` when its CM enters the
*circle of acceptance* of radius ``R`` about ``P_{k+1}``; after the last
waypoint it goes on along the last segment's line. A straight line is the
two-point path with no switching (``line=True``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path as _FilePath

import numpy as np

__all__ = ["Path", "load_path", "PathError"]


class PathError(ValueError):
    """A path that cannot be followed (too few points, repeated points, ...)."""


@dataclass(frozen=True)
class Path:
    """Waypoints of straight segments.

    Attributes:
        waypoints: ``(M, 2)`` points [m], M >= 2, consecutive points distinct.
        acceptance_radius: radius of the circle of acceptance [m], > 0.
        line: True for a straight line (no switching, the line through the first
            two points followed for ever).
    """

    waypoints: tuple[tuple[float, float], ...]
    acceptance_radius: float = 0.5
    line: bool = False

    def __post_init__(self):
        try:
            pts = np.asarray(self.waypoints, dtype=float)
        except (TypeError, ValueError):
            raise PathError(f"waypoints must be a list of (x, y) points, got "
                            f"{self.waypoints!r}") from None
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise PathError(f"waypoints must be (x, y) pairs, got an array of shape "
                            f"{pts.shape}")
        if pts.shape[0] < 2:
            raise PathError(f"a path needs at least two points, got {pts.shape[0]}")
        if not np.all(np.isfinite(pts)):
            raise PathError("waypoints must be finite")
        gaps = np.hypot(*np.diff(pts, axis=0).T)
        if np.any(gaps < 1e-9):
            k = int(np.flatnonzero(gaps < 1e-9)[0])
            raise PathError(f"waypoints {k} and {k + 1} are the same point "
                            f"({pts[k, 0]:g}, {pts[k, 1]:g}) m: a segment needs two "
                            f"distinct ends")
        r = float(self.acceptance_radius)
        if not (math.isfinite(r) and r > 0):
            raise PathError(f"acceptance_radius must be > 0 m, got {self.acceptance_radius!r}")
        if self.line and pts.shape[0] != 2:
            raise PathError("a straight line is given by two points")
        object.__setattr__(self, "waypoints", tuple(map(tuple, pts.tolist())))
        object.__setattr__(self, "acceptance_radius", r)

    @classmethod
    def straight(cls, start=(0.0, 0.0), angle: float = 0.0) -> "Path":
        """The straight line through ``start`` with path angle ``angle`` [rad]
        (default: the x axis, travelled towards +x).

        Args:
            start: a point of the line [m].
            angle: its direction [rad].
        """
        x0, y0 = (float(z) for z in start)
        return cls(((x0, y0), (x0 + math.cos(angle), y0 + math.sin(angle))), line=True)

    @property
    def points(self) -> np.ndarray:
        """The waypoints as an ``(M, 2)`` array [m]."""
        return np.array(self.waypoints)

    @property
    def n_segments(self) -> int:
        return len(self.waypoints) - 1

    def angle(self, k: int) -> float:
        """Path angle ``gamma_k`` of segment ``k`` [rad].

        Args:
            k: the segment index.
        """
        (xa, ya), (xb, yb) = self.waypoints[k], self.waypoints[k + 1]
        return math.atan2(yb - ya, xb - xa)

    def segment_parameters(self, k: int) -> np.ndarray:
        """``[x_k, y_k, gamma_k]``, what a guidance law reads of segment ``k``.

        Args:
            k: the segment index.
        """
        return np.array([*self.waypoints[k], self.angle(k)])

    def cross_track_error(self, positions, k: int) -> np.ndarray:
        """Signed cross-track error (P1) of CM positions to segment ``k``'s line [m].

        Args:
            positions: ``(K, 2)`` CM positions [m].
            k: the segment index.
        """
        pos = np.atleast_2d(np.asarray(positions, dtype=float))
        xk, yk, g = self.segment_parameters(k)
        return -(pos[:, 0] - xk) * math.sin(g) + (pos[:, 1] - yk) * math.cos(g)

    def distance_to_next(self, position, k: int) -> float:
        """Distance [m] from a CM position to the end ``P_{k+1}`` of segment ``k``.

        Args:
            position: ``(p_x, p_y)`` [m].
            k: the segment index.
        """
        xb, yb = self.waypoints[k + 1]
        return float(math.hypot(position[0] - xb, position[1] - yb))

    def switches(self, k: int) -> bool:
        """Whether reaching ``P_{k+1}`` switches to another segment (or marks the
        final waypoint reached).

        Args:
            k: the segment index.
        """
        return not self.line

    def to_dict(self) -> dict:
        return {"waypoints": [list(p) for p in self.waypoints],
                "acceptance_radius": self.acceptance_radius, "line": self.line}


def load_path(path) -> Path:
    """A waypoint path from a TOML file::

        acceptance_radius = 0.5          # m (optional)
        waypoints = [[0, 0], [6, 0], [6, 6], [12, 6]]

    Args:
        path: the file.
    """
    import tomllib

    path = _FilePath(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise PathError(f"path file {path} does not exist") from None
    except tomllib.TOMLDecodeError as err:
        raise PathError(f"path file {path} is not valid TOML: {err}") from None
    except UnicodeDecodeError:
        raise PathError(f"path file {path} is not UTF-8 text (a binary file?)") from None
    except IsADirectoryError:
        raise PathError(f"path file {path} is a folder") from None
    if "waypoints" not in data:
        raise PathError(f"path file {path} has no 'waypoints' list")
    unknown = sorted(set(data) - {"waypoints", "acceptance_radius"})
    if unknown:
        raise PathError(f"path file {path}: unknown keys {unknown} (expected 'waypoints', "
                        "'acceptance_radius')")
    return Path(tuple(map(tuple, data["waypoints"])),
                data.get("acceptance_radius", 0.5))
