"""Fig. 5: lateral undulation, complex and control-oriented models overlaid.

    python studies/fig5_lateral_undulation.py --out out/fig5
"""
from _paper_figure import main

if __name__ == "__main__":
    main("fig5")
