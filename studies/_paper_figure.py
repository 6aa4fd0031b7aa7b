"""Shared body of the Fig. 5 and Fig. 6 studies (kept out of the package: it only parses
arguments and calls :func:`snakeocp.reproduce.reproduce_figures`)."""

import argparse
import json
import sys

from snakeocp.reproduce import reproduce_figures


def main(figure: str) -> None:
    ap = argparse.ArgumentParser(description=f"Reproduce the paper's {figure}: both models.")
    ap.add_argument("--out", default=f"out/{figure}")
    ap.add_argument("--rtol", type=float, default=1e-8)
    args = ap.parse_args()
    summary = reproduce_figures(args.out, figures=(figure,), rtol=args.rtol, atol=args.rtol,
                                progress=lambda m: print(m, file=sys.stderr))
    print(json.dumps(summary[figure]["ratio_control_oriented_to_complex"]))
    print(f"wrote {args.out}/{figure}.png", file=sys.stderr)
