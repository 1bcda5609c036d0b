# Two entry points: `make run` (main job) and `make test` (whole suite). Both create .venv when missing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# the kernels compiled ahead of time (simulator/jit.py): rebuilt when a kernel module changes; without it (no C
# compiler, say) every kernel compiles with numba's JIT, with the same results and about 1 s more start-up
AOT := $(VENV)/.aot
KERNEL_SOURCES := simulator/jit.py scoring/aot.py simulator/kernels.py controllers/lqr.py controllers/switching.py \
	controllers/rate_limit.py controllers/mcpilco/policy/kernels.py controllers/mcpilco/deployment/kernels.py

.PHONY: run test test-generic records lint bench clean browser aot docs

$(STAMP): pyproject.toml setup.py scoring/gym_hook.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

$(AOT): $(STAMP) $(KERNEL_SOURCES)
	$(PY) -m scoring.aot build || echo "note: kernels not compiled ahead of time; numba's JIT compiles them"
	touch $(AOT)

aot: $(AOT)

run: $(AOT)
	$(PY) -m scoring.run --controller mcpilco --robot pendubot --out results/pendubot/mcpilco

# the leaderboard's browser test needs Debian's chromium; installed here when missing and apt is usable (root)
browser:
	@command -v chromium >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1 && \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null) \
	  || echo "chromium not installed: the browser test will be skipped"; }

# the suite on TEST_WORKERS processes (pytest-xdist; TEST_WORKERS=0: in this process). --dist loadgroup keeps the
# tests of one @pytest.mark.xdist_group on one worker (a module's shared fixture is then set up once)
# and tests/conftest.py fills numba's cache (tests/numba_warm.py) before the workers start
TEST_WORKERS ?= 2
test: $(AOT) browser
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadgroup

# the result-pinning tests once more in a second numeric environment, whatever the CPU: numba's JIT for its
# generic x86-64 target instead of the kernels compiled ahead of time, numpy's loops at their x86-64-v2 baseline
# (no AVX2 / AVX-512), OpenBLAS's SSE3 kernels. numpy's loops and OpenBLAS's kernels change the last bits of the
# MC-PILCO and TVLQR runs, so a pin that holds only on the machine that made it fails here
# (docs/reproducibility.md). .ci/run runs it after `make test`
GENERIC_ENV := DPBENCH_JIT=1 NUMBA_CPU_NAME=generic NPY_DISABLE_CPU_FEATURES="X86_V3 X86_V4" OPENBLAS_CORETYPE=Prescott
# (issue 9's score bars, 8664 runs, are bars and not pins: not repeated)
PINNING_TESTS := tests/test_pinned_results.py tests/test_mcpilco_trained.py tests_records tests/test_seeds.py tests/test_stages.py \
	tests/test_stage_cli.py tests/test_v3.py tests/test_hw.py --deselect tests/test_mcpilco_trained.py::test_issue_9_score_bars
test-generic: $(AOT)
	$(GENERIC_ENV) $(PY) -m pytest -n $(TEST_WORKERS) --dist loadgroup $(PINNING_TESTS)

# the record checks: MC-PILCO's dated rounds replayed from their records in docs/notebook/mcpilco/records/
# (tests_records/; minutes, not part of make test)
records: $(AOT)
	$(PY) -m pytest tests_records -n $(TEST_WORKERS) --dist loadgroup

lint: $(AOT)
	$(PY) -m ruff check .

# the documentation site (mkdocs.yml, docs/) into build/site; --strict: a warning (a broken link, a page or an API
# object not found) fails the build
docs: $(STAMP)
	$(PY) -m mkdocs build --strict

bench: $(AOT)
	$(PY) benchmarks/bench_simulator.py

clean:
	rm -rf $(VENV) results simulator/_aot
