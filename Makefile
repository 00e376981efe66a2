# Every target bootstraps .venv from pyproject.toml when it is missing or older.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: venv run test test-slow test-browser browser lint serve bench suite report clean clean-cache

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

run: venv
	MPLBACKEND=Agg $(BIN)/viapoint sweep experiments/paper.yaml --out results/paper
	MPLBACKEND=Agg $(BIN)/viapoint sweep experiments/pareto.yaml --out results/pareto
	@echo "reports: results/paper/report.md and results/pareto/report.md"

# Both cores (pytest-xdist): the suite is a few hundred short, single-threaded tests.
test: venv lint
	MPLBACKEND=Agg $(BIN)/python -m pytest -q -n 2

# The dashboard in real Chromium (Debian's chromium and chromium-driver) and the gym's
# render_mode="human" under a virtual display (xvfb), installed here when absent.
browser:
	@command -v chromium >/dev/null && command -v chromedriver >/dev/null && command -v xvfb-run >/dev/null || \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver \
	   xvfb xauth >/dev/null)

test-browser: venv browser
	MPLBACKEND=Agg $(BIN)/python -m pytest -q -m browser tests/ui

test-slow: venv
	MPLBACKEND=Agg $(BIN)/python -m pytest -q -m slow

lint: venv
	$(BIN)/ruff check .

serve: venv
	$(BIN)/viapoint serve

bench: venv
	MPLBACKEND=Agg $(BIN)/python -m bench.run

# The benchmark's quick subset, every optimiser: results/benchmark-quick/report.md
suite: venv
	MPLBACKEND=Agg $(BIN)/viapoint benchmark default --quick --budget 2000 --out results/benchmark-quick \
	  --optimizers cmaes-bfgs,bfgs,lbfgsb,cmaes,nelder-mead,random,ng:TwoPointsDE

# numba keys its cache on each file's own time stamp, not on the kernels it calls (CONTRIBUTING.md)
clean-cache:
	find env -name '*.nbi' -delete -o -name '*.nbc' -delete
	find env -type d -name 'numba-*' -prune -exec rm -rf {} +

clean: clean-cache
	rm -rf $(VENV) results .pytest_cache .ruff_cache
