"""``snakeocp reproduce``: the paper's Figs. 5 and 6 and a summary table."""

from __future__ import annotations

from ..reproduce import reproduce_figures
from ._common import add_json_flag, emit_json, info
from ._output import Output


def register(sub) -> None:
    """Add this command's parser to the ``snakeocp`` sub-commands.

    Args:
        sub: the sub-parsers object of the main parser (``add_subparsers()``).
    """
    p = sub.add_parser("reproduce", help="write the paper's Figs. 5 and 6 and a summary",
                       description="Simulate both models in the Fig. 5 and Fig. 6 "
                                   "scenarios (0-200 s) and write overlaid figures, the "
                                   "trajectories (CSV) and a summary table.")
    p.add_argument("--out", default="out/reproduce", help="output folder (default out/reproduce)")
    p.add_argument("--rtol", type=float, default=1e-8)
    p.add_argument("--atol", type=float, default=1e-8)
    add_json_flag(p)
    p.set_defaults(func=run)


#: the folder this command fills (checked before the run, see snakeocp.cli._output)
OUTPUTS = {"out": Output(kind="dir", files=(
    "fig5.png", "fig6.png", "summary.json", "summary.md",
    *(f"{fig}_{m}.csv" for fig in ("fig5", "fig6") for m in ("complex", "control-oriented"))))}


def run(args) -> int:
    """Write the paper's Figs. 5 and 6 and the summary table; returns the exit status.

    Args:
        args: the parsed (and configuration-resolved) command-line arguments.
    """
    from ..simulate import MIN_ATOL
    if not 0 < args.rtol < 1:             # before minutes of simulation, as simulate checks
        raise ValueError(f"--rtol must be in (0, 1), got {args.rtol!r}")
    if not MIN_ATOL <= args.atol < 1:
        raise ValueError(f"--atol must be in [{MIN_ATOL:g}, 1), got {args.atol!r}")
    summary = reproduce_figures(args.out, rtol=args.rtol, atol=args.atol, progress=info)
    info(f"wrote {args.out}/fig5.png, fig6.png, summary.md, summary.json")
    info(open(f"{args.out}/summary.md").read())
    if args.json:
        emit_json(summary)
    return 0
