# fuzzyseg: every target installs what it needs first, so each works on a fresh clone.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
export MPLBACKEND ?= Agg

.PHONY: install kernels demo test test-fast fuzz bench paper lint clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

# compile the numeric kernels once, into the package (fuzzyseg_cli/_kernels/CODE_ID/, not in
# git), so that no run compiles them (docs/formats.md "Caches"): about 2.5 min of CPU after
# a change to the code, 0.2 s when they are built already
kernels: $(STAMP)
	$(BIN)/python -m fuzzyseg_cli.warmup

install: kernels

DEMO := logs/demo
demo: kernels
	$(BIN)/fuzzyseg simulate --world office --duration 180 --seed 0 --out $(DEMO)/office-seed0.mcap
	$(BIN)/fuzzyseg info $(DEMO)/office-seed0.mcap
	$(BIN)/fuzzyseg map $(DEMO)/office-seed0.mcap --out $(DEMO)/office-seed0.map.json --plot $(DEMO)/office-seed0.map.png
	$(BIN)/fuzzyseg localize $(DEMO)/office-seed0.mcap --out $(DEMO)/office-seed0.localized.mcap
	$(BIN)/fuzzyseg report $(DEMO)/office-seed0.localized.mcap --out $(DEMO)/report
	@echo "demo done: open $(DEMO)/report/report.md"

test: kernels
	$(BIN)/python -m pytest -q -p no:cacheprovider

# the unit and property tests only: no end-to-end CLI runs, no real-robot data (~1 min)
test-fast: kernels
	$(BIN)/python -m pytest -q -p no:cacheprovider -m "not slow and not realdata"

# the readers fuzzed with 20 000 mutated inputs each (MCAP, CARMEN, line map, map YAML, map image,
# TOML: 120 000 in all), at low priority; only FuzzysegError may escape
FUZZ_EXAMPLES ?= 20000
fuzz: $(STAMP)
	FUZZ_EXAMPLES=$(FUZZ_EXAMPLES) FUZZ_PROGRESS=$(CURDIR)/.venv/fuzz-progress.txt \
		nice -n 19 $(BIN)/python -m pytest -q -p no:cacheprovider \
		tests/test_fuzz.py -s --hypothesis-show-statistics

bench: kernels
	$(BIN)/python -m benchmarks.run

paper: kernels
	$(BIN)/python -m benchmarks.paper

lint: $(STAMP)
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) build *.egg-info fuzzyseg_cli/_kernels
