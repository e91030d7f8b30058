# Two commands do all the set-up on a fresh machine (see README.md):
#   make run    installs into .venv and runs the main job (the quick v3 board)
#   make test   installs into .venv and runs the tests
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test test-benchmarl bench lint chromium

# BenchMARL needs torchrl<0.12 (the main pins have a newer one): its own venv and constraints file.
BM_VENV  := .venv-benchmarl
BM_STAMP := $(BM_VENV)/.installed

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c constraints.txt -e ".[dev]"
	touch $(STAMP)

# The quick v3 board, and its web page (site/v3-quick/index.html, viewed with no network; the path is printed).
run: $(STAMP)
	$(BIN)/swarm-env leaderboard --suite v3-quick --out leaderboard/v3-quick --workers 2 --html site/v3-quick

# CI (CI=true) also runs the tests marked `expensive`, and the BenchMARL tests in their own venv.
# tests/test_html.py opens the web leaderboard in Debian's headless Chromium: installed here when missing.
test: $(STAMP) chromium
	$(BIN)/python -m pytest -q -n 2 $(if $(CI),-m "expensive or not expensive",)
	$(if $(CI),$(MAKE) test-benchmarl,)

chromium:
	@command -v chromium >/dev/null || (apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y chromium)

$(BM_STAMP): pyproject.toml constraints-benchmarl.txt
	$(PYTHON) -m venv $(BM_VENV)
	$(BM_VENV)/bin/pip install --quiet --upgrade pip
	$(BM_VENV)/bin/pip install --quiet -c constraints-benchmarl.txt -e ".[benchmarl]" pytest hypothesis
	touch $(BM_STAMP)

test-benchmarl: $(BM_STAMP)
	$(BM_VENV)/bin/python -m pytest -q -p no:cacheprovider -m "expensive or not expensive" tests/test_benchmarl.py

bench: $(STAMP)
	$(BIN)/pip install --quiet -c constraints.txt -e ".[dev,bench]"
	$(BIN)/python benchmarks/bench_core.py --readme README.md
	$(BIN)/python benchmarks/bench_eval.py

lint: $(STAMP)
	$(BIN)/ruff check .
