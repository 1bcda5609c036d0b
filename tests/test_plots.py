"""Robustness / time-series PNGs and the swing-up GIF: files written, valid, and robust to failed runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from scoring.animation import PALETTE, UP, animate_swingup, frame_indices
from scoring.plots import (
    MODEL_PARAMETERS,
    _cells,
    _ylim,
    cost_normaliser,
    nominal_value,
    plot_robustness,
    plot_timeseries,
)
from simulator.stage import load_stage
from simulator.trajectory import Trajectory
from tests.conformance import conformance_path

STAGE = load_stage("v2")
PARAMS = STAGE.robot_parameters("pendubot")
FILES = (
    "model_robustness.png",
    "meas_noise_robustness.png",
    "u_noise_robustness.png",
    "u_responsivenesses.png",
    "delay_robustness.png",
    "score_plot.png",
)
SCORES = {
    "model": 0.6,
    "measurement_noise": 0.55,
    "u_noise": 0.5,
    "u_responsiveness": 0.9,
    "delay": 0.45,
    "perturbation": 0.62,
    "overall": 0.603,
}


def synthetic_runs(seed: int = 0, all_failed: bool = False) -> pd.DataFrame:
    """The real per-run layout: 210 model rows, 21 x 10 rows per noise sweep, 21, 21 and 50 rows."""
    rng = np.random.default_rng(seed)
    rows = []

    def add(criterion: str, parameter: str, value: float, rep: int, ok: bool, cost: float) -> None:
        success = bool(ok) and not all_failed
        rows.append(
            {
                "criterion": criterion,
                "parameter": parameter,
                "value": float(value),
                "repetition": rep,
                "seed": f"{criterion}/{value}/{rep}",
                "success": success,
                "q1": np.pi,
                "q2": 0.0,
                "dq1": 0.0,
                "dq2": 0.0,
                "cost": cost if success else np.nan,
                "failure": "" if success else "diverged",
            }
        )

    for name in MODEL_PARAMETERS:
        nominal = nominal_value(PARAMS, name)
        values = np.linspace(0.75, 1.25, 21) * nominal if nominal else np.linspace(-0.1, 0.1, 21)
        for j, v in enumerate(values):
            add("model", name, v, 0, abs(j - 10) < 6, 10.0 * (1.0 + 0.05 * abs(j - 10)))
    for criterion, hi in (("measurement_noise", 0.5), ("u_noise", 1.1)):
        for v in np.linspace(0.0, hi, 21):
            for rep in range(10):
                add(criterion, "sigma", v, rep, rng.random() > v / hi, 10.0 * (1.0 + v + 0.1 * rng.random()))
    for v in np.linspace(0.1, 2.0, 21):
        add("u_responsiveness", "k", v, 0, v > 0.3, 10.0 * (1.0 + abs(v - 1.0)))
    for v in np.linspace(0.0, 0.04, 21):
        add("delay", "delay", v, 0, v < 0.02, 10.0 * (1.0 + 50.0 * v))
    for p in range(50):
        add("perturbation", "profile", p, 0, rng.random() < 0.6, 10.0 * (1.0 + rng.random()))
    return pd.DataFrame(rows)


def _check_png(path: Path, min_side: int = 300, max_side: int = 1500) -> None:
    assert path.is_file() and path.stat().st_size > 5_000
    with Image.open(path) as im:
        assert im.format == "PNG"
        im.verify()
    with Image.open(path) as im:
        assert min_side <= min(im.size) and max(im.size) <= max_side
        assert len(im.convert("RGB").getcolors(1 << 20) or [1] * 1000) > 10  # not a blank image


def test_synthetic_layout() -> None:
    runs = synthetic_runs()
    assert runs.groupby("criterion").size().to_dict() == {
        "model": 210,
        "measurement_noise": 210,
        "u_noise": 210,
        "u_responsiveness": 21,
        "delay": 21,
        "perturbation": 50,
    }


def test_plot_robustness_writes_six_pngs(tmp_path: Path) -> None:
    paths = plot_robustness(synthetic_runs(), SCORES, PARAMS, tmp_path / "plots")
    assert [p.name for p in paths] == list(FILES)
    for p in paths:
        _check_png(p)
    with Image.open(paths[0]) as model, Image.open(paths[1]) as noise:
        assert model.size[1] > noise.size[1]  # the 5 x 2 grid is the tall one


def test_plot_robustness_all_failed_and_nan_costs(tmp_path: Path) -> None:
    runs = synthetic_runs(all_failed=True)
    assert runs["cost"].isna().all()
    paths = plot_robustness(runs, {k: 0.0 for k in SCORES}, PARAMS, tmp_path)
    for p in paths:
        _check_png(p)


def test_cost_normaliser() -> None:
    runs = synthetic_runs()
    first = runs[(runs["criterion"] == "measurement_noise") & (runs["value"] == 0.0)]
    assert cost_normaliser(runs) == pytest.approx(np.median(first["cost"]))
    runs.loc[first.index, "cost"] = 0.0  # zero normaliser -> median of all positive finite costs
    costs = runs["cost"].to_numpy(float)
    assert cost_normaliser(runs) == pytest.approx(np.median(costs[np.isfinite(costs) & (costs > 0)]))
    runs["cost"] = np.nan
    assert cost_normaliser(runs) == 1.0


def test_ylim_and_cells() -> None:
    assert _ylim(np.array([1.0, 2.0, np.nan]), 1.1) == (0.0, pytest.approx(2.2))
    assert _ylim(np.array([1.0, 1.5]), 1.0) == (0.95, 1.5)
    assert _ylim(np.array([1.0, 40.0]), 1.1) == (0.0, 5.0)
    assert _ylim(np.array([np.nan]), 1.1) == (0.0, 5.0)
    assert _ylim(np.array([0.5]), 1.0) == (0.0, 0.5)  # never an inverted axis
    left, width = _cells(np.array([0.0, 1.0, 3.0]))
    np.testing.assert_allclose(left, [-0.5, 0.5, 2.0])
    np.testing.assert_allclose(width, [1.0, 1.5, 2.0])


def _upright(n: int = 1001) -> Trajectory:
    T = STAGE.time_grid()[:n]
    X = np.zeros((n, 4))
    X[:, 0] = np.pi * np.minimum(1.0, T / 1.0)  # swings up linearly in 1 s, then stays upright
    return Trajectory(T=T, X=X, U=np.zeros((n, 2)))


def test_timeseries_png(tmp_path: Path) -> None:
    _check_png(plot_timeseries(_upright(), PARAMS, tmp_path / "timeseries.png"))


def test_frame_indices_pick_nearest_sample() -> None:
    T = STAGE.time_grid()[:5000]
    idx = frame_indices(T, 25)
    assert len(idx) == 250
    np.testing.assert_allclose(T[idx], np.arange(250) / 25.0, atol=1e-9)


def test_gif_frames_and_upright_pose(tmp_path: Path) -> None:
    size = 160
    path = animate_swingup(_upright(), PARAMS, tmp_path / "up.gif", fps=25, size=size)
    with Image.open(path) as im:
        assert im.format == "GIF" and im.size == (size, size)
        assert im.n_frames == 51  # t = 0 ... 2.0 s every 0.04 s
        assert im.info["duration"] == 40
        im.seek(im.n_frames - 1)
        rgb = im.convert("RGB")
    # upright: the end effector sits (l1 + l2) above the shoulder, drawn in the "up" colour
    scale = size / (2.3 * (PARAMS.l1 + PARAMS.l2))
    x, y = size / 2.0, size / 2.0 - scale * (PARAMS.l1 + PARAMS.l2)
    assert rgb.getpixel((round(x), round(y))) == tuple(PALETTE[3 * UP : 3 * UP + 3])


def test_gif_of_diverged_run(tmp_path: Path) -> None:
    traj = _upright(101)
    traj.X[50:] = np.nan
    with Image.open(animate_swingup(traj, PARAMS, tmp_path / "nan.gif", size=64)) as im:
        assert im.n_frames == 6


def test_published_trajectory_gif(tmp_path: Path) -> None:
    csv = conformance_path("published_trajectories", "pendubot", "mcpilco", "sim_swingup.csv")
    with Image.open(animate_swingup(csv, PARAMS, tmp_path / "sim_video.gif")) as im:
        assert im.n_frames == 250 and im.size == (320, 320)
