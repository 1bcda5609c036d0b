"""``python -m leaderboard.build --stage v3|hw``: a small build (one robot, few runs, lqr beside two registered
controllers that fail to build / fault while running), reuse by fingerprint, the published rows, bad flags."""

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from controllers import registry
from leaderboard import build

ROOT = Path(__file__).resolve().parents[1]
FAULTY = {"build_fails": ("tests.fixtures.stage_build_fails", "test: its build raises"),
          "run_fails": ("tests.fixtures.stage_run_fails", "test: raises after 0.5 s")}


@pytest.fixture
def faulty_registry(monkeypatch):
    """Two more registered controllers, picked up by the builder like any registry entry."""
    for name, entry in FAULTY.items():
        monkeypatch.setitem(registry.CONTROLLERS, name, entry)
    return list(FAULTY)


def read_csv(path: Path) -> list[list[str]]:
    with path.open(newline="") as fh:
        return list(csv.reader(fh))


def small_v3(folder: Path, t_final: float = 12.0) -> Path:
    """Stage v3 with 12 s runs and 3 resets (still named v3: its results go to results/v3, its page is v3.html)."""
    import copy

    from simulator.stage import load_stage

    raw = copy.deepcopy(load_stage("v3").raw)
    raw["t_final"] = t_final
    raw["v3"]["n_resets"] = 3
    path = folder / "small_v3.yml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_v3_build_scores_every_registered_controller_and_reuses(tmp_path, faulty_registry, capsys):
    stage = small_v3(tmp_path)
    args = ["--stage", str(stage), "--robots", "pendubot", "--controllers", "lqr", *faulty_registry,
            "--repetitions", "2", "--out", str(tmp_path)]
    assert build.main(args) == 0
    root = tmp_path / "results" / "v3" / "pendubot"
    lqr = json.loads((root / "lqr" / "scores.json").read_text())
    assert lqr["kind"] == "v3" and lqr["v3"]["repetitions"] == 2 and 0 < lqr["v3"]["score_mean"] < 1
    runs = read_csv(root / "lqr" / "v3_runs.csv")
    scores = [float(r[3]) for r in runs[1:]]
    assert len(scores) == 2 and lqr["v3"]["score_mean"] == pytest.approx(sum(scores) / 2, rel=1e-12)
    for name in ("v3_timeseries.png", "v3_uptime.png", "swingup.gif"):
        assert (root / "lqr" / name).is_file()
    broken = json.loads((root / "build_fails" / "scores.json").read_text())
    assert "no controller for the pendubot" in broken["error"] and broken["v3"]["score_mean"] == 0.0
    assert broken["v3"]["n_failed"] == 2
    faulted = json.loads((root / "run_fails" / "scores.json").read_text())
    assert "error" not in faulted and faulted["v3"]["n_failed"] == 2  # each run failed, scored 0
    header, *rows = read_csv(tmp_path / "tables" / "v3_pendubot.csv")
    assert header[1] == "Score (uptime / 12 s)"
    by_name = {r[0]: r for r in rows}
    assert by_name["lqr"][1] == f"{lqr['v3']['score_mean']:.3f} ± {lqr['v3']['score_std']:.3f}"
    assert by_name["lqr"][4] == "2 (seed 0)" and by_name["lqr"][5] == "0"
    assert by_name["build_fails"][1] == "0.000 ± 0.000" and "failed: " in by_name["build_fails"][-1]
    assert "2 runs failed" in by_name["run_fails"][-1]
    published = yaml.safe_load((ROOT / "leaderboard" / "published_v3.yml").read_text())["pendubot"]
    for name, row in published.items():
        assert by_name[name + " (published v3)"][1] == f"{row['score']:.3f}"
    means = [float(r[1].split(" ")[0]) for r in rows]
    assert means == sorted(means, reverse=True)
    page = (tmp_path / "site" / "v3.html").read_text()
    assert 'id="v3-pendubot"' in page and "vimppi (published v3)" in page and 'href="v3/pendubot/lqr.html"' in page
    assert "no controller for the pendubot" in (tmp_path / "site" / "v3" / "pendubot" / "build_fails.html").read_text()
    assert (tmp_path / "charts" / "v3_pendubot_scores.png").is_file()
    for other in ("index.html", "hw.html"):  # the navigation leads somewhere even before those stages are built
        assert (tmp_path / "site" / other).is_file()
    assert "Not built yet" in (tmp_path / "site" / "hw.html").read_text()
    capsys.readouterr()
    assert build.main(args) == 0
    assert capsys.readouterr().out.count("unchanged, reusing stored result") == 3
    assert build.main([*args[:-3], "3", "--out", str(tmp_path), "--controllers", "lqr"]) == 0  # another K: rescored
    assert json.loads((root / "lqr" / "scores.json").read_text())["v3"]["repetitions"] == 3
    (root / "build_fails" / "scores.json").write_text("{not json")  # a damaged stored result: rescored
    capsys.readouterr()
    assert build.main(args) == 0
    assert "[v3 pendubot/build_fails] scoring" in capsys.readouterr().out
    small_v3(tmp_path, t_final=10.0)  # the stage file changed: rescored
    capsys.readouterr()
    assert build.main([*args[:-3], "3", "--out", str(tmp_path), "--controllers", "lqr"]) == 0
    assert "[v3 pendubot/lqr] scoring" in capsys.readouterr().out
    # one robot more: the pendubot's stored results stay on the page and in its table
    assert build.main(["--stage", str(stage), "--robots", "acrobot", "--controllers", "lqr", "--repetitions", "1",
                       "--seeds", "0-1", "--out", str(tmp_path)]) == 0
    page = (tmp_path / "site" / "v3.html").read_text()
    assert 'id="v3-pendubot"' in page and 'id="v3-acrobot"' in page and 'href="v3/pendubot/build_fails.html"' in page
    assert (tmp_path / "tables" / "v3_acrobot.md").read_text().count("| lqr |") == 1
    acro = json.loads((tmp_path / "results" / "v3" / "acrobot" / "lqr" / "scores.json").read_text())
    assert acro["seeds"] == [0, 1] and acro["v3"]["repetitions"] == 1  # one repetition of each of two seeds
    assert "| 2 (seeds 0,1) |" in (tmp_path / "tables" / "v3_acrobot.md").read_text()


def test_hw_build_beside_the_real_robot_results(tmp_path, faulty_registry):
    args = ["--stage", "hw", "--robots", "acrobot", "--controllers", "lqr", "build_fails", "--experiments", "2",
            "--out", str(tmp_path)]
    assert build.main(args) == 0
    root = tmp_path / "results" / "hw" / "acrobot"
    lqr = json.loads((root / "lqr" / "scores.json").read_text())
    assert lqr["kind"] == "hw" and lqr["hw"]["n_experiments"] == 2
    assert len(read_csv(root / "lqr" / "hw_experiments.csv")) == 3
    header, *rows = read_csv(tmp_path / "tables" / "hw_acrobot.csv")
    assert header == ["Controller", "Successes", "Best score", "Mean score", "Where"]
    by_name = {r[0]: r for r in rows}
    assert by_name["lqr"][1] == f"{lqr['hw']['successes']}/2" and by_name["lqr"][4].startswith("simulated")
    assert by_name["build_fails"][1:4] == ["0/2", "0.000", "0.000"]
    real = yaml.safe_load((ROOT / "leaderboard" / "published_hw.yml").read_text())["acrobot"]
    for name, row in real.items():
        r = by_name[name + " (measured on the robot)"]
        assert r[1:4] == [f"{row['successes']}/{row['experiments']}", f"{row['best']:.3f}", f"{row['mean']:.3f}"]
        assert r[4] == "measured on the robot (IROS 2024)"
    page = (tmp_path / "site" / "hw.html").read_text()
    assert "measured on the robot" in page and 'class="published"' in page
    assert (tmp_path / "site" / "hw" / "acrobot" / "lqr.html").is_file()
    assert (tmp_path / "tables" / "hw_acrobot.md").read_text().count("(measured on the robot)") == len(real)
    from leaderboard.stages import chart_bars
    from simulator.stage import load_stage

    bars = {b[0]: b for b in chart_bars(load_stage("hw"), "acrobot", {"mcpilco": {"hw": lqr["hw"]}})}
    assert bars["mcpilco"][3] == f"{lqr['hw']['successes']}/2" and not bars["mcpilco"][4]
    assert bars["mcpilco (robot)"][1:] == (real["mcpilco"]["mean"], None, "10/10", True)  # ours and the robot's apart


@pytest.mark.parametrize("argv, message", [
    (["--stage", "v9"], "unknown stage 'v9'"),
    (["--stage", "v3", "--repetitions", "0"], "--repetitions must be >= 1"),
    (["--stage", "hw", "--repetitions", "2"], "--repetitions is for a v3-kind stage"),
    (["--stage", "v3", "--experiments", "2"], "--experiments is for an hw-kind stage"),
    (["--experiments", "2"], "--experiments is for an hw-kind stage"),
    (["--stage", "hw", "--seeds", "0-1"], "takes one --seed"),
    (["--stage", "v3", "--scheduler", "local:1"], "--scheduler does not apply to stage v3"),
    (["--stage", "v3", "--repetitions", "two"], "argument --repetitions: invalid int value: 'two'"),
    (["--jobs", "-2"], "--jobs must be >= 0"),  # it once started a full build
    (["--stage", "v3", "--seed", "-1"], "--seed must be >= 0"),
])
def test_bad_flags_are_one_line_errors(argv, message, capsys):
    assert build.main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_bad_stage_through_the_command_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "leaderboard.build", "--stage", "v7", "--out", str(tmp_path)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 2
    assert re.fullmatch(r"error: unknown stage 'v7' \(valid: v2, v3, hw[^\n]*\n", proc.stderr), proc.stderr
    assert not any(tmp_path.iterdir())  # nothing written


def fake_stage_results(tmp: Path) -> dict:
    """Stored-looking v3 and hw results of one controller with images, written under tmp/results/<stage>."""
    from PIL import Image

    from leaderboard.stages import failure_scores
    from simulator.stage import load_stage

    out = {}
    for name, images in (("v3", ("v3_uptime.png", "v3_timeseries.png", "swingup.gif")),
                         ("hw", ("hw_scores.png", "timeseries.png", "swingup.gif"))):
        stage = load_stage(name)
        scores = failure_scores("alpha", "pendubot", stage, [0], 10, "")
        scores.pop("error")
        part = scores[name]
        part.update({"score_mean": 0.4321, "score_std": 0.0123, "score_max": 0.5, "swingups_mean": 7.0}
                    if name == "v3" else {"successes": 3, "best": 0.5432, "mean": 0.1234})
        folder = tmp / "results" / name / "pendubot" / "alpha"
        folder.mkdir(parents=True)
        for img in images:
            Image.new("RGB", (60, 40), (200, 30, 30)).save(folder / img)
        (tmp / "charts").mkdir(exist_ok=True)
        Image.new("RGB", (80, 50), (30, 30, 200)).save(tmp / "charts" / f"{name}_pendubot_scores.png")
        (folder / "scores.json").write_text(json.dumps(scores))
        out[name] = (stage, {"pendubot": {"alpha": scores}})
    return out


def test_every_stage_page_in_headless_chromium(tmp_path, monkeypatch):
    from PIL import Image

    from leaderboard.site import STAGE_PAGES, build_site, build_stage_site, refresh_other_pages, stage_page
    from tests.test_leaderboard import PUBLISHED, fake_scores, run_chromium

    site = tmp_path / "site"
    v2_folder = tmp_path / "results" / "pendubot" / "alpha"
    v2_folder.mkdir(parents=True)
    Image.new("RGB", (60, 40), (200, 30, 30)).save(v2_folder / "score_plot.png")
    (v2_folder / "scores.json").write_text(json.dumps(fake_scores(0.512, 0.701)))
    build_site(site, tmp_path / "results", tmp_path / "charts", {"pendubot": {"alpha": fake_scores(0.512, 0.701)}},
               PUBLISHED)
    for stage, results in fake_stage_results(tmp_path).values():
        build_stage_site(site, tmp_path / "results" / stage.name, tmp_path / "charts", stage, results)
    monkeypatch.setitem(registry.CONTROLLERS, "alpha", ("tests.fixtures.stage_run_fails", "test"))
    refresh_other_pages(tmp_path, "none")  # all three from the stored results, as a build does
    visits = {"index.html": ("v2", 0, ">alpha</a></td><td>0.512</td><td>0.701</td>"),
              "v3.html": ("v3", 1, ">alpha</a></td><td>0.432 ± 0.012</td><td>7.0 ± 0.0</td>"),
              "hw.html": ("hw", 1, ">alpha</a></td><td>3/10</td><td>0.543</td><td>0.123</td><td>simulated"),
              "v3/pendubot/alpha.html": ("v3", 3, "score_mean"),
              "hw/pendubot/alpha.html": ("hw", 3, "successes"),
              "pendubot/alpha.html": ("v2", 1, "realai_score")}
    for rel, (stage, n_images, expected) in visits.items():
        page = site / rel
        proc = run_chromium(page.as_uri(), tmp_path, "--dump-dom")
        errors = [ln for ln in proc.stderr.splitlines() if "CONSOLE" in ln]
        assert not errors, (rel, errors)
        dom = proc.stdout
        assert f'data-images="{n_images}/{n_images}"' in dom, (rel, re.findall(r'data-images="[^"]*"', dom))
        assert 'data-styled="1"' in dom, rel
        assert expected in dom, rel
        nav = re.search(r'<nav class="stages".*?</nav>', dom, re.DOTALL).group(0)
        links = re.findall(r'<a href="([^"]+)"( aria-current="page")?>', nav)
        assert len(links) == len(STAGE_PAGES)
        current = [href for href, cur in links if cur]
        assert current and current[0].endswith(stage_page(stage)), (rel, links)
        for href, _ in links:  # every stage page the navigation names exists
            assert (page.parent / href).resolve().is_file(), (rel, href)
    hw = run_chromium((site / "hw.html").as_uri(), tmp_path, "--dump-dom").stdout
    row = re.search(r'<tr class="published"><td>ar_eapo \(measured on the robot\)</td>.*?</tr>', hw).group(0)
    assert "<td>10/10</td><td>0.711</td><td>0.646</td><td>measured on the robot (IROS 2024)</td>" in row
