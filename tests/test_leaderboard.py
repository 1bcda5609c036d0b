import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from leaderboard import build
from leaderboard.site import build_site
from leaderboard.tables import all_tables, markdown

ROOT = Path(__file__).resolve().parents[1]
PUBLISHED = yaml.safe_load((ROOT / "leaderboard" / "published_v2.yml").read_text())


def fake_scores(perf: float, rob: float) -> dict:
    return {
        "robot": "pendubot", "controller": "x", "stage": "v2", "kind": "v2", "seeds": [0],
        "performance": {"swingup_success": 1, "swingup_time": 1.234, "energy": 8.5, "torque_cost": 2.25,
                        "torque_smoothness": 0.0123, "velocity_cost": 99.5, "realai_score": perf},
        "robustness": {"model": 0.5, "measurement_noise": 0.25, "u_noise": 1.0, "u_responsiveness": 0.9,
                       "delay": 0.3, "perturbation": 0.6, "overall": rob},
        "average": 0.5 * (perf + rob),
    }


def test_tables_sorted_with_marked_published_rows():
    res = {"ours_a": fake_scores(0.4, 0.9), "ours_b": fake_scores(0.6, 0.2)}
    tables = all_tables(res, PUBLISHED["pendubot"])
    names = [r[0] for r in tables["summary"][1]]
    avgs = [float(r[3]) for r in tables["summary"][1]]
    assert avgs == sorted(avgs, reverse=True)
    assert "ours_a" in names and "tvlqr (published v2)" in names
    rob = {r[0]: r for r in tables["robustness"][1]}
    assert rob["ours_a"][1:] == ["50.0", "25.0", "100.0", "90.0", "30.0", "60.0", "0.900"]
    assert rob["tvlqr (published v2)"][-1] == "0.767"
    md = markdown(*tables["performance"])
    assert "| ours_b | 1/1 | 1.23 | 8.50 | 2.25 | 0.012 | 99.50 | 0.600 |" in md


def chromium() -> str:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        pytest.skip("chromium not installed (make test installs Debian's chromium when it can)")
    return path


def run_chromium(url: str, tmp: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         f"--user-data-dir={tmp / 'profile'}", "--enable-logging=stderr", "--v=0", "--virtual-time-budget=3000",
         "--allow-file-access-from-files", *extra, url],
        capture_output=True, text=True, timeout=120, check=False,
    )


def test_site_in_headless_chromium(tmp_path):
    results_dir, charts, site = tmp_path / "results", tmp_path / "charts", tmp_path / "site"
    results = {"pendubot": {"alpha": fake_scores(0.512, 0.701)}, "acrobot": {"alpha": fake_scores(0.333, 0.444)}}
    for robot in results:
        folder = results_dir / robot / "alpha"
        folder.mkdir(parents=True)
        for name in ("score_plot.png", "timeseries.png", "model_robustness.png"):
            Image.new("RGB", (60, 40), (200, 30, 30)).save(folder / name)
        Image.new("P", (40, 40)).save(folder / "swingup.gif")
        charts.mkdir(exist_ok=True)
        Image.new("RGB", (80, 50), (30, 30, 200)).save(charts / f"{robot}_robustness_bars.png")
        Image.new("RGB", (80, 50), (30, 200, 30)).save(charts / f"{robot}_perf_vs_rob.png")
    pages = build_site(site, results_dir, charts, results, PUBLISHED)
    assert (site / "pendubot" / "alpha.html") in pages
    for page, n_images in ((site / "index.html", 4), (site / "acrobot" / "alpha.html", 4)):
        proc = run_chromium(page.as_uri(), tmp_path, "--dump-dom")
        errors = [ln for ln in proc.stderr.splitlines() if "CONSOLE" in ln]
        assert not errors, errors
        dom = proc.stdout
        assert f'data-images="{n_images}/{n_images}"' in dom, re.findall(r"data-images=\"[^\"]*\"", dom)
        assert 'data-styled="1"' in dom  # the shared stylesheet loaded
    dom = run_chromium((site / "index.html").as_uri(), tmp_path, "--dump-dom").stdout
    row = re.search(r'<table id="pendubot-summary">.*?</table>', dom, re.DOTALL).group(0)
    assert ">alpha</a></td><td>0.512</td><td>0.701</td><td>0.607</td>" in row
    assert "0.333" in dom and "tvlqr (published v2)" in dom
    shot = tmp_path / "index.png"
    run_chromium((site / "index.html").as_uri(), tmp_path, f"--screenshot={shot}", "--window-size=1280,1600")
    with Image.open(shot) as img:
        assert img.size == (1280, 1600)
        assert len(np.unique(np.asarray(img.convert("L")))) > 5  # not a blank page


def test_build_reuses_unchanged_results(tmp_path, capsys):
    args = ["--robots", "pendubot", "--controllers", "lqr", "--out", str(tmp_path), "--jobs", "1"]
    assert build.main(args) == 0
    first = json.loads((tmp_path / "results" / "pendubot" / "lqr" / "scores.json").read_text())
    assert (tmp_path / "tables" / "pendubot_summary.md").read_text().count("| lqr |") == 1
    assert (tmp_path / "site" / "index.html").is_file() and (tmp_path / "charts" / "pendubot_perf_vs_rob.png").is_file()
    capsys.readouterr()
    other = tmp_path / "results" / "pendubot" / "tvlqr"
    other.mkdir(parents=True)
    (other / "scores.json").write_text(json.dumps(fake_scores(0.61, 0.79)))
    assert build.main(args) == 0
    assert "unchanged, reusing stored result" in capsys.readouterr().out
    summary = (tmp_path / "tables" / "pendubot_summary.md").read_text()
    assert "| tvlqr | 0.610 | 0.790 | 0.700 |" in summary  # stored results of controllers not rebuilt stay listed
    assert json.loads((tmp_path / "results" / "pendubot" / "lqr" / "scores.json").read_text()) == first


def test_build_rejects_unknown_names(capsys):
    assert build.main(["--controllers", "nope"]) == 2
    assert "unknown controller 'nope'" in capsys.readouterr().err


def seeded(perf: float, per_seed: list[float]) -> dict:
    """A several-seed scores.json: robustness is the mean, with std/min/max."""
    s = fake_scores(perf, float(np.mean(per_seed)))
    s["seeds"] = list(range(len(per_seed)))
    s["std"] = {k: 0.0 for k in s["robustness"]} | {"overall": float(np.std(per_seed, ddof=1))}
    return s


def test_several_seeds_rank_by_the_mean_and_show_mean_and_std(tmp_path):
    from leaderboard.tables import seeds_note

    # b is better on seed 0 (0.9) but worse on the mean: the mean decides
    res = {"a": seeded(0.5, [0.6, 0.6, 0.6]), "b": seeded(0.5, [0.9, 0.1, 0.2])}
    tables = all_tables(res, {})
    rows = tables["summary"][1]
    assert [r[0] for r in rows] == ["a", "b"]
    assert rows[1][2] == f"{np.mean([0.9, 0.1, 0.2]):.3f} ± {np.std([0.9, 0.1, 0.2], ddof=1):.3f}"
    assert "±" in tables["robustness"][1][0][-1]
    note = seeds_note(res)
    assert "over 3 seeds (0-2)" in note and "mean" in note
    pages = build_site(tmp_path / "site", tmp_path / "results", tmp_path / "charts", {"pendubot": res}, {})
    index = pages[0].read_text()
    assert "over 3 seeds" in index and "±" in index


def test_build_with_seeds_and_a_scheduler(tmp_path):
    from tests.small_stage import small_stage_file

    stage = small_stage_file(tmp_path, reps=2, profiles=2)
    out = tmp_path / "lb"
    code = build.main(["--robots", "pendubot", "--controllers", "lqr", "--seeds", "0-1", "--stage", str(stage),
                       "--out", str(out), "--scheduler", "local:1"])
    assert code == 0
    scores = json.loads((out / "results" / "pendubot" / "lqr" / "scores.json").read_text())
    assert scores["seeds"] == [0, 1] and set(scores["per_seed"]) == {"0", "1"}
    assert "0.000 ± 0.000" in (out / "tables" / "pendubot_summary.md").read_text()  # lqr fails every run
    assert "over 2 seeds" in (out / "site" / "index.html").read_text()
    inputs = json.loads((out / "results" / "pendubot" / "lqr" / "inputs.json").read_text())
    assert inputs["seeds"] == [0, 1]
    again = build.main(["--robots", "pendubot", "--controllers", "lqr", "--seeds", "0-1", "--stage", str(stage),
                        "--out", str(out)])
    assert again == 0  # unchanged inputs: reused
    assert build.main(["--seeds", "2-1"]) == 2
    assert build.main(["--scheduler", "bogus"]) == 2
