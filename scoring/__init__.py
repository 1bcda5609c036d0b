"""Scoring: performance criteria and RealAI score, the robustness benchmark, plots, and the library API.

    import scoring
    ev = scoring.evaluate("mcpilco", "pendubot", seeds="0-4")
    scoring.score_trajectory("trajectory.csv", "pendubot")
"""

from scoring.api import Evaluation, evaluate, score_trajectory

__all__ = ["Evaluation", "evaluate", "score_trajectory"]
