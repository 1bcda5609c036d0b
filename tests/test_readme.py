"""The README is for users and says only what is measured: its example prints what the README says it prints, its
score table is the stored leaderboard's, and it is short and points only to files in the repository."""

from __future__ import annotations

import csv
import re
import subprocess
import sys

from tests.cli import ROOT, env
from tests.tolerance import fraction_tolerance

README = ROOT / "README.md"
#: tolerance of the chaotic numbers the example prints (the robustness score and the average). On one machine they
#: are exact; across CPUs the last bits of the arithmetic differ, and a few runs near the success boundary may end
#: otherwise. One of the 210 model runs moves the robustness score by 1/1260, one level of a 21-level sweep by
#: 1/126: 0.02 allows two or three such levels. The performance numbers (one nominal run, not chaotic over its 10 s:
#: pinned to 1e-12 in tests/test_pinned_results.py) must match to the printed digits.
CHAOTIC_TOL = 0.02


def section(name: str) -> str:
    text = README.read_text()
    return text.split(f"<!-- {name}:start -->", 1)[1].split(f"<!-- {name}:end -->", 1)[0]


def fenced(block: str, language: str) -> str:
    return block.split(f"```{language}\n", 1)[1].split("```", 1)[0]


def numbers(line: str) -> tuple[str, dict[str, float]]:
    """('tvlqr', {'performance': 0.61, 'torque smoothness': 0.0107, ...}) of one printed line."""
    label = line.split()[0]
    found = re.findall(r"(performance|torque smoothness|robustness|average) (\d+\.\d+)", line)
    return label, {key: float(value) for key, value in found}


def run_example(tmp_path, name: str) -> tuple[str, list[str], list[str]]:
    """(code, printed lines, the lines the README shows) of the README block ``name``, run as written."""
    block = section(name)
    code, shown = fenced(block, "python"), fenced(block, "text").strip().splitlines()
    script = tmp_path / f"{name}.py"
    script.write_text(code)
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env(), capture_output=True, text=True,
                          timeout=900, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return code, proc.stdout.strip().splitlines(), shown


def test_readme_example_prints_what_the_readme_shows(tmp_path):
    code, printed, shown = run_example(tmp_path, "readme-example")
    assert "scoring.evaluate(" in code and "def get_control_batch" in code
    assert len(printed) == len(shown) == 2, (printed, shown)
    for got_line, want_line in zip(printed, shown, strict=True):
        got_label, got = numbers(got_line)
        want_label, want = numbers(want_line)
        assert got_label == want_label and set(got) == set(want) == {"performance", "torque smoothness",
                                                                      "robustness", "average"}, (got_line, want_line)
        assert got["performance"] == want["performance"], (got_line, want_line)
        assert got["torque smoothness"] == want["torque smoothness"], (got_line, want_line)
        for key in ("robustness", "average"):
            assert abs(got[key] - want[key]) <= CHAOTIC_TOL, (key, got_line, want_line)
    # what the text beside the example says: the filter lowers the smoothness cost and raises the performance
    (_, plain), (_, smoothed) = (numbers(line) for line in shown)
    assert smoothed["torque smoothness"] < plain["torque smoothness"]
    assert smoothed["performance"] > plain["performance"]


def test_readme_score_table_is_the_stored_leaderboard():
    rows = re.findall(r"^\| (.+?) \| (\d\.\d{3}) \| (\d\.\d{3}) \|$", section("readme-scores"), flags=re.MULTILINE)
    assert len(rows) >= 5, rows
    stored = {}
    for robot in ("pendubot", "acrobot"):
        with open(ROOT / "leaderboard" / "tables" / f"{robot}_summary.csv") as fh:
            stored[robot] = {row["Controller"]: row["Avg. score"] for row in csv.DictReader(fh)}
    for name, pendubot, acrobot in rows:
        name = name.strip("`")
        assert stored["pendubot"][name] == pendubot, (name, stored["pendubot"].get(name), pendubot)
        assert stored["acrobot"][name] == acrobot, (name, stored["acrobot"].get(name), acrobot)


def test_readme_is_short_starts_with_its_title_and_points_inside_the_repository():
    text = README.read_text()
    lines = text.splitlines()
    assert len(lines) <= 300, len(lines)
    assert lines[0].startswith("# "), lines[0]
    assert "../shared" not in text and not re.search(r"\bissue \d+", text, flags=re.IGNORECASE)
    links = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text)
    assert links
    for link in links:
        assert not link.startswith(("http://", "https://", "/")), link
        assert (ROOT / link).exists(), link
    for path in re.findall(r"`((?:docs|tests|benchmarks|simulator|leaderboard)/[\w./-]+\.(?:md|py|yml))`", text):
        assert (ROOT / path).exists(), path


def test_docs_name_no_file_outside_the_repository():
    for page in sorted((ROOT / "docs").rglob("*.md")):
        assert "../shared" not in page.read_text(), page


def test_every_module_the_docs_run_exists():
    """Each ``python -m MODULE`` of the README and the reference pages names a module of this checkout (a moved
    module's old name in a command would fail for the user)."""
    import importlib.util
    import re

    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    named = {m for page in pages for m in re.findall(r"python -m ([A-Za-z_][\w.]*[\w])", page.read_text())}
    assert "scoring.run" in named and "controllers.mcpilco.train" in named
    missing = sorted(m for m in named if m != "pytest" and importlib.util.find_spec(m) is None)
    assert missing == []


def test_readme_stages_example_prints_what_the_readme_shows(tmp_path):
    """The one API on v2, v3 and hw: the README's lines, the chaotic numbers (robustness, average, the v3 uptime
    scores, the hw scores) within CHAOTIC_TOL, the rest (labels, counts, the performance score) as printed."""
    code, printed, shown = run_example(tmp_path, "readme-stages")
    assert 'stage=stage' in code and '("v2", "v3", "hw")' in code
    assert len(printed) == len(shown) == 3, (printed, shown)
    for got, want in zip(printed, shown, strict=True):
        number = r"\d+\.\d+|\d+(?=/10\b)"
        assert re.sub(number, "#", got) == re.sub(number, "#", want), (got, want)
        got_n, want_n = (list(map(float, re.findall(number, s))) for s in (got, want))
        if "stage v2" in want:
            assert got_n[0] == want_n[0], (got, want)  # the nominal run's RealAI score: not chaotic
        if "stage hw" in want:
            # 10 chaotic experiments: the success count within its binomial tolerance (tests/tolerance.py); the
            # best and mean scores move with it (one experiment more or less), so only their format is compared
            k_got, k_want = got_n[0], want_n[0]
            assert abs(k_got - k_want) / 10 <= fraction_tolerance(k_want / 10, 10), (got, want)
            continue
        assert all(abs(a - b) <= CHAOTIC_TOL for a, b in zip(got_n, want_n, strict=True)), (got, want)


def test_the_learning_table_is_the_benchmarks_record():
    """The README's learning table is benchmarks/results/learning.json's final-recipe rows, as they came out."""
    import json

    rows = [r for r in json.loads((ROOT / "benchmarks" / "results" / "learning.json").read_text())
            if r["recipe"] == "v4" and not r.get("superseded")]  # (a row run again after a fix of the recipe)
    block = (ROOT / "README.md").read_text().split("<!-- readme-learning:start -->")[1].split(
        "<!-- readme-learning:end -->")[0]
    shown = [[c.strip() for c in line.strip("|").split("|")] for line in block.strip().splitlines()[2:]]
    want = [[r["stage"], r["robot"], str(r["seed"]), f"{r['successes']}/{r['n']}", f"{r['mean']:.3f}",
             f"{r['robot_time_s']:.1f} s", f"{r['train_wall_s'] / 60:.1f} min"] for r in rows]
    assert shown == want and any(r[:5] == ["hw", "pendubot", "0", "9/10", "0.577"] for r in shown)
