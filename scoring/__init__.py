"""Scoring: performance criteria and RealAI score, the robustness benchmark, plots, and the library API.

    import scoring
    ev = scoring.evaluate("mcpilco", "pendubot", seeds="0-4")
    scoring.score_trajectory("trajectory.csv", "pendubot")
    scoring.evaluate(scoring.from_policy(policy, "pendubot"), "pendubot", stage="v3")  # an RL policy
    scoring.compare(ev)  # ev beside the leaderboard's stored and published rows (the same as ev.compare())

The API is imported on first use (the CLI and the worker pool's fork server start without it).
"""

from __future__ import annotations

from typing import Any

__all__ = ["Evaluation", "compare", "evaluate", "from_policy", "score_trajectory"]


def __getattr__(name: str) -> Any:
    if name == "from_policy":
        from scoring.policy import from_policy

        return from_policy
    if name == "compare":  # in scoring.comparison: a submodule scoring.compare, once imported, would hide it
        from scoring.comparison import compare

        return compare
    if name in __all__:
        from scoring import api

        return getattr(api, name)
    raise AttributeError(f"module 'scoring' has no attribute {name!r}")
