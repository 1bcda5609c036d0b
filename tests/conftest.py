"""Shared fixtures: where the conformance data lives (one helper: tests/conformance.py); the order in which
``make test`` (pytest -n 2, --dist loadgroup) hands out the tests, and numba's cache filled before it does."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conformance import conformance_path

# A test run started in the background of a non-interactive shell (`cmd &`, as a CI runner or nohup may start it)
# inherits an ignored SIGINT (POSIX), and so would every CLI subprocess it starts, which then cannot be interrupted:
# the Ctrl-C tests (tests/test_cli_faults.py) need Python's default handling there. A Python handler here becomes
# SIG_DFL across exec in the children, where Python installs its own.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

#: the longest tests (measured with --durations with numba's cache filled first, 21 Dec, two runs on an otherwise
#: idle 2-core machine: 9-45 s each, most of them several processes), longest first, so that the two workers of
#: ``pytest -n 2`` end together instead of one of them finishing a long test alone at the end. Only the order
#: changes; every test runs. (--dist loadgroup hands out the 5 tests of the dask_cluster group, ~80 s together,
#: before any of these.)
LONGEST_FIRST = (
    "tests/test_api_readme.py::",
    "tests/test_wheel.py::",
    "tests/test_properties.py::test_controller_outputs",
    "tests/test_cli_faults.py::test_ctrl_c_concurrent_runs_and_tampered_checkpoints",
    "tests/test_stage_cli.py::test_v3_registered_controller_writes_its_scores_and_plots",
    "tests/test_mcpilco_global.py::test_tiny_training_runs_end_to_end_and_the_controller_runs_on_v3",
    "tests/test_v3.py::",
    "tests/test_leaderboard_stages.py::test_v3_build_scores_every_registered_controller_and_reuses",
    "tests/test_cli_faults.py::test_uncopyable_factory_product_gets_one_instance_per_run",
    "tests/test_cli_faults.py::test_ctrl_c_interrupts_a_file_spec_run_in_its_workers_and_the_rerun_resumes",
    "tests/test_cli_faults.py::test_sys_exit_in_get_control_fails_those_runs_and_the_benchmark_completes",
    "tests/test_rate_limit.py::test_a_rate_limited_deployment_is_batched_on_v3_and_equals_the_slow_loop",
)


ROOT = Path(__file__).resolve().parents[1]


def pytest_configure(config: pytest.Config) -> None:
    """In the controller of ``pytest -n N`` (N > 0), before the workers start: numba's cache filled once by two
    processes side by side (tests/numba_warm.py says why), instead of by the workers compiling the same kernels at
    the same time. With a warm cache (a second run) this takes ~2 s. A failure is a notice, not an error."""
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None) or config.option.collectonly:
        return
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    t0 = time.monotonic()
    procs = [subprocess.Popen([sys.executable, "-m", "tests.numba_warm", group], cwd=ROOT, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for group in ("mpc", "rest")]
    failed = []
    for proc in procs:
        try:
            output, _ = proc.communicate(timeout=600)
        except subprocess.TimeoutExpired:
            proc.kill()
            output, _ = proc.communicate()
        if proc.returncode != 0:
            failed.append(f"{proc.args[-1]}: exit {proc.returncode}: {output.strip()[-500:]}")
    line = f"numba cache filled in {time.monotonic() - t0:.0f} s (tests/numba_warm.py)"
    if failed:
        line = "notice: filling numba's cache failed (the tests compile what they need): " + "; ".join(failed)
    print(line, file=sys.stderr)


def _rank(item: pytest.Item) -> int:
    return next((i for i, prefix in enumerate(LONGEST_FIRST) if item.nodeid.startswith(prefix)), len(LONGEST_FIRST))


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    items.sort(key=_rank)  # stable: collection order within each rank and among all other tests


@pytest.fixture
def conformance() -> Path:
    """The conformance folder; skipped with its path as the reason (failed under DPBENCH_REQUIRE_CONFORMANCE)."""
    return conformance_path()


@pytest.fixture
def torch_globals():
    """train.main sets torch's process-wide settings (threads, float64, flush-denormal) and restores them on return,
    also when it exits: checked here, since flushed subnormals would break later tests in the same process
    (hypothesis refuses to generate floats then)."""
    import torch

    threads, dtype = torch.get_num_threads(), torch.get_default_dtype()
    yield
    assert (torch.get_num_threads(), torch.get_default_dtype()) == (threads, dtype)
    assert torch.tensor(1e-310, dtype=torch.float64).item() != 0.0  # subnormals not flushed
