"""Reproduce the paper's Figs. 5 and 6: both models, overlaid, with a summary table."""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from .models import make_model
from .reports import trajectory_summary
from .scenarios import paper_scenario
from .simulate import simulate
from .validity import check_trajectory, issue

__all__ = ["reproduce_figures", "run_scenario", "FIGURES"]

FIGURES = {"fig5": "Fig. 5: lateral undulation", "fig6": "Fig. 6: eel-like motion"}


def run_scenario(name: str, model_name: str, *, solver="idas", rtol=1e-8, atol=1e-8,
                 params=None, progress: Callable | None = None, model=None):
    """Simulate the paper's scenario ``name`` on ``model_name``; returns (traj, summary).
    A run outside its model's range issues an :class:`~snakeocp.validity.EnvelopeWarning`.

    Args:
        name: the scenario (see :func:`~snakeocp.scenarios.paper_scenario`).
        model_name: ``"complex"`` or ``"control-oriented"``.
        solver: ``"idas"`` or ``"cvodes"``.
        rtol, atol: integrator tolerances.
        params: model coefficients (None: the paper's preset).
        progress: called as ``progress(t_reached, t_final)`` during the run.
        model: a model to simulate in place of a new one built from ``model_name``
            and ``params``.
    """
    sc = paper_scenario(name, model_name)
    model = model or make_model(model_name, params)
    timepts = sc.timepts()
    traj = simulate(model, sc.gait, sc.controller, timepts=timepts, params=params,
                    solver=solver, rtol=rtol, atol=atol, progress=progress)
    issue(check_trajectory(model, traj))          # the model's range (snakeocp.validity)
    return traj, trajectory_summary(traj, sc.velocity_window, sc.turns)


def reproduce_figures(out_dir, *, figures=("fig5", "fig6"), rtol=1e-8, atol=1e-8,
                      progress: Callable[[str], None] | None = None) -> dict:
    """Write ``fig5.png``, ``fig6.png`` and ``summary.json``/``summary.md`` to ``out_dir``.

    Returns the summary: per figure and model, the mean forward velocity over
    [20, 40] s, the heading change of each turn, and the control-oriented /
    complex ratios.

    Args:
        out_dir: the folder written (created if missing).
        figures: which of :data:`FIGURES` to reproduce.
        rtol, atol: integrator tolerances.
        progress: called with a line of text before each simulation.
    """
    import json

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .plotting import plot_comparison, style

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = {}
    for fig in figures:
        trajs, rows = [], {}
        for model_name in ("complex", "control-oriented"):
            if progress:
                progress(f"{fig}: simulating the {model_name} model")
            traj, s = run_scenario(fig, model_name, rtol=rtol, atol=atol)
            trajs.append(traj)
            rows[model_name] = s
            traj.to_csv(out / f"{fig}_{model_name}.csv")
        c, co = rows["complex"], rows["control-oriented"]
        ratios = {"mean_forward_velocity": co["mean_forward_velocity"] / c["mean_forward_velocity"]}
        for k, (tc, tco) in enumerate(zip(c.get("turns", []), co.get("turns", []))):
            ratios[f"turn{k + 1}_heading_change"] = (tco["heading_change"] /
                                                     tc["heading_change"])
        summary[fig] = {"complex": c, "control-oriented": co,
                        "ratio_control_oriented_to_complex": ratios}
        f = plot_comparison(trajs, FIGURES.get(fig, fig))
        with style():                                   # its savefig settings
            f.savefig(out / f"{fig}.png", dpi=120)
        plt.close(f)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
    (out / "summary.md").write_text(summary_table(summary))
    return summary


def summary_table(summary: dict) -> str:
    """The summary of :func:`reproduce_figures` as a Markdown table.

    Args:
        summary: the dictionary :func:`reproduce_figures` returns.
    """
    lines = ["| figure | model | mean forward velocity [20, 40] s [m/s] | turn 1 [deg] | "
             "turn 2 [deg] | final position [m] |", "|---|---|---|---|---|---|"]
    for fig, rows in summary.items():
        for model_name in ("complex", "control-oriented"):
            r = rows[model_name]
            turns = [f"{t['heading_change_deg']:+.1f}" for t in r.get("turns", [])]
            turns += [""] * (2 - len(turns))
            fp = r["final_position"]
            lines.append(f"| {fig} | {model_name} | {r['mean_forward_velocity']:.4f} | "
                         f"{turns[0]} | {turns[1]} | ({fp[0]:.2f}, {fp[1]:.2f}) |")
        rat = rows["ratio_control_oriented_to_complex"]
        lines.append(f"| {fig} | ratio CO/complex | {rat['mean_forward_velocity']:.3f} | "
                     f"{rat.get('turn1_heading_change', float('nan')):.3f} | "
                     f"{rat.get('turn2_heading_change', float('nan')):.3f} | |")
    return "\n".join(lines) + "\n"
