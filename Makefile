# Every target bootstraps .venv from pyproject.toml when it is missing or older.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: venv run test test-slow lint serve bench report clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

run: venv
	MPLBACKEND=Agg $(BIN)/viapoint sweep experiments/paper.yaml --out results/paper
	MPLBACKEND=Agg $(BIN)/viapoint sweep experiments/pareto.yaml --out results/pareto
	@echo "reports: results/paper/report.md and results/pareto/report.md"

test: venv lint
	MPLBACKEND=Agg $(BIN)/python -m pytest -q

test-slow: venv
	MPLBACKEND=Agg $(BIN)/python -m pytest -q -m slow

lint: venv
	$(BIN)/ruff check .

serve: venv
	$(BIN)/viapoint serve

bench: venv
	MPLBACKEND=Agg $(BIN)/python -m bench.run

clean:
	rm -rf $(VENV) results .pytest_cache .ruff_cache
