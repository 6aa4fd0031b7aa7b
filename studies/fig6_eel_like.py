"""Fig. 6: eel-like motion, complex and control-oriented models overlaid.

    python studies/fig6_eel_like.py --out out/fig6
"""
from _paper_figure import main

if __name__ == "__main__":
    main("fig6")
