"""A result next to the stored results and the published rows of the same robot and stage: the table
``python -m scoring.run`` prints on every stage, ``Evaluation.compare()`` / ``scoring.compare(ev)`` for the Python
API, and the tables of the stages without robustness sweeps (v3, hw) that the leaderboard's pages show.

    import scoring
    ev = scoring.evaluate("my_ctl.py:CONTROLLER", "pendubot", stage="v3")
    ev.compare()             # pandas DataFrame: this run, our stored rows, the published ones
    scoring.compare(ev)      # the same table

The stored and published rows are read from the leaderboard's data files (:mod:`scoring.board`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from scoring.board import BOARD, published, stored_results, stored_scores

if TYPE_CHECKING:
    from simulator.stage import Stage

THIS_RUN = " (this run)"
#: the suffixes of the reference rows (not ours) in the v3 and hw tables
PUBLISHED_V3 = " (published v3)"
MEASURED = " (measured on the robot)"


# ------------------------------------------------------------------------------------------ the v3 and hw tables
def _runs_seeds_text(scores: dict) -> str:
    seeds = scores.get("seeds") or [0]
    return f"seed {seeds[0]}" if len(seeds) == 1 else f"seeds {','.join(map(str, seeds))}"


def v3_table(results: dict[str, dict], pub: dict[str, dict], t_final: float) -> tuple[tuple[str, ...], list]:
    """Ours (mean ± std over the runs) and the published rows, by mean score (descending)."""
    from scoring.v3 import recovery_text

    header = ("Controller", f"Score (uptime / {t_final:g} s)", "Swing-ups per run", "Score range", "Runs",
              "Passive-joint limit [Nm]", "Control segments (scoring.v3.recovery)", "Source")
    limit = float(published("v3").get("controller_passive_limit", 6.0))
    rows = []
    for name, s in results.items():
        p = s["v3"]
        n = p["repetitions"] * len(s.get("seeds") or [0])
        note = "ours" + (f"; failed: {s['error']}" if s.get("error") else
                         f"; {p['n_failed']} runs failed (scored 0)" if p.get("n_failed") else "")
        rows.append((p["score_mean"], [
            name, f"{p['score_mean']:.3f} ± {p['score_std']:.3f}",
            f"{p['swingups_mean']:.1f} ± {p.get('swingups_std', 0.0):.1f}",
            f"{p['score_min']:.3f}–{p['score_max']:.3f}", f"{n} ({_runs_seeds_text(s)})",
            f"{p['controller_passive_limit']:g}", recovery_text(p), note]))
    for name, p in pub.items():
        rows.append((float(p["score"]), [name + PUBLISHED_V3, f"{float(p['score']):.3f}", "", "", "1 (unseeded)",
                                         f"{limit:g}", "", "published (ICRA 2025), one run"]))
    rows.sort(key=lambda r: -r[0])
    return header, [r[1] for r in rows]


def hw_table(results: dict[str, dict], pub: dict[str, dict]) -> tuple[tuple[str, ...], list]:
    """Ours (simulated hardware-like stage) and the real-robot rows, by mean score then successes."""
    header = ("Controller", "Successes", "Best score", "Mean score", "Where")
    rows = []
    for name, s in results.items():
        p = s["hw"]
        where = f"simulated (hw stage, {_runs_seeds_text(s)})" + (f"; failed: {s['error']}" if s.get("error") else "")
        rows.append(((p["mean"], p["successes"]), [name, f"{p['successes']}/{p['n_experiments']}", f"{p['best']:.3f}",
                                                   f"{p['mean']:.3f}", where]))
    for name, p in pub.items():
        rows.append(((float(p["mean"]), int(p["successes"])), [
            name + MEASURED, f"{p['successes']}/{p['experiments']}", f"{float(p['best']):.3f}",
            f"{float(p['mean']):.3f}", "measured on the robot (IROS 2024)"]))
    rows.sort(key=lambda r: (-r[0][0], -r[0][1]))
    return header, [r[1] for r in rows]


def stage_table(stage: Stage, results: dict[str, dict], robot: str) -> tuple[tuple[str, ...], list]:
    """The table of a v3 / hw stage: ``results`` ({name: scores}) beside the published rows of ``robot``."""
    pub = published(stage.kind).get(robot, {})
    return v3_table(results, pub, stage.t_final) if stage.kind == "v3" else hw_table(results, pub)


# ------------------------------------------------------------------------------------------------- the comparison
def _v2_seeds_text(scores: dict[str, Any]) -> str:
    seeds = scores.get("seeds") or [scores.get("seed")]
    return f"mean of {len(seeds)} seeds" if len(seeds) > 1 else f"seed {seeds[0]}"


def _v2_rows(robot: str, label: str, scores: dict[str, Any]) -> tuple[tuple[str, ...], list[list[Any]]]:
    from controllers.registry import BASELINES, is_available

    header = ("controller", "perf.", "rob.", "avg.", "source")
    perf = (scores.get("performance") or {}).get("realai_score")
    rob = (scores.get("robustness") or {}).get("overall")
    this = "this run" + (f" ({_v2_seeds_text(scores)})" if len(scores.get("seeds") or []) > 1 else "")
    rows: list[list[Any]] = [[label, perf, rob, scores.get("average"), this]]
    for name in BASELINES:
        if name == label:
            continue
        stored = stored_scores(robot, name)
        if stored is not None:
            rows.append([name, (stored.get("performance") or {}).get("realai_score"),
                         (stored.get("robustness") or {}).get("overall"), stored.get("average"),
                         f"ours (stored, {_v2_seeds_text(stored)})"])
        else:
            state = "not computed (python -m leaderboard.build)" if is_available(name) else "not implemented yet"
            rows.append([name, None, None, None, f"ours: {state}"])
    for name, row in published("v2").get(robot, {}).items():
        avg = (row["performance"] + row["robustness"]) / 2
        rows.append([name + " (published)", row["performance"], row["robustness"], avg, "reference v2"])
    return header, rows


def _stage_rows(robot: str, label: str, scores: dict[str, Any]) -> tuple[tuple[str, ...], list[list[Any]]]:
    """A v3 / hw result in the stage's leaderboard table (:func:`stage_table`), beside our stored rows of that
    stage (a stage file of another name has none) and the published ones."""
    from simulator.stage import load_stage

    stage = load_stage(scores["stage"]) if scores["stage"] in ("v3", "hw") else None
    results = {label + THIS_RUN: scores}
    if stage is not None and stage.sha256 == scores.get("stage_sha256"):
        stored = stored_results(BOARD, stage, [robot])[robot]
        results |= {name: s for name, s in stored.items() if name != label}
    if stage is None:
        stage = _KindOnly(scores)
    header, rows = stage_table(stage, results, robot)
    return tuple(header), [list(r) for r in rows]


class _KindOnly:
    """What :func:`stage_table` reads of a stage, for a stage file that is not stored here (v3 / hw kind)."""

    def __init__(self, scores: dict[str, Any]):
        self.kind, self.name = scores["kind"], scores["stage"]
        self.t_final = 60.0 if self.kind == "v3" else 10.0


def comparison(scores: dict[str, Any]) -> tuple[tuple[str, ...], list[list[Any]]]:
    """(header, rows) of a ``scores.json`` content next to the stored and published rows of its robot and stage;
    the first row (v2) or the row marked " (this run)" (v3, hw) is the result itself."""
    kind = scores.get("kind", "v2")
    if kind == "v2":
        return _v2_rows(scores["robot"], scores["controller"], scores)
    return _stage_rows(scores["robot"], scores["controller"], scores)


def compare(evaluation: Any) -> Any:
    """A pandas DataFrame of an :class:`~scoring.evaluation.Evaluation` (or its ``scores`` dict) next to the stored
    and published rows of the same robot and stage (:func:`comparison`), on any stage kind (v2, v3, hw and stage
    files of these kinds): the rows of the table ``python -m scoring.run`` prints, unrounded."""
    import pandas as pd

    scores = evaluation if isinstance(evaluation, dict) else evaluation.scores
    header, rows = comparison(scores)
    return pd.DataFrame(rows, columns=list(header))


def _cell(v: Any) -> str:
    if v is None:
        return "   -  "
    if isinstance(v, float):
        return f"{v:6.3f}"
    return str(v)


def comparison_table(robot: str, label: str, scores: dict[str, Any]) -> str:
    """:func:`comparison` as the text table the CLI prints (any stage kind)."""
    header, rows = comparison({**scores, "robot": robot, "controller": label})
    cells = [list(header)] + [[_cell(v) for v in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    widths[0] = max(widths[0], 28)

    def line(r: list[str]) -> str:
        first = f"{r[0]:<{widths[0]}}"
        return " ".join([first, *(f"{v:>{w}}" if i < len(r) - 1 else v for i, (v, w) in
                                  enumerate(zip(r[1:], widths[1:]), start=1))]).rstrip()

    return "\n".join(line(r) for r in cells)
