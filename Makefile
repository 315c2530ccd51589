# The two commands: `make demo` and `make test`. Both create .venv themselves.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
OUT    ?= out

.PHONY: demo test lint typecheck unit bench clean xvfb

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# Stamps: reinstall when pyproject.toml changes.
$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(VENV)/.installed-dev: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@ $(VENV)/.installed

$(VENV)/.installed-bench: pyproject.toml $(VENV)/.installed
	$(BIN)/python -m pip install --quiet -e '.[bench]'
	touch $@

demo: $(VENV)/.installed
	$(BIN)/beliefsim presets
	$(BIN)/beliefsim run q1  --seed 7 --out $(OUT)/q1  
	$(BIN)/beliefsim run q2a --seed 7 --out $(OUT)/q2a 
	$(BIN)/beliefsim run q2b --seed 7 --out $(OUT)/q2b 
	@echo "wrote:"; find $(OUT)/q1 $(OUT)/q2a $(OUT)/q2b -type f | sort

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check src tests bench
	$(BIN)/ruff format --check src tests bench

typecheck: $(VENV)/.installed-dev
	$(BIN)/mypy

unit: $(VENV)/.installed-dev
	SDL_VIDEODRIVER=dummy SDL_AUDIODRIVER=dummy MPLBACKEND=Agg $(BIN)/python -m pytest -q

# The window test runs the real pygame window under Xvfb; install it when missing
# (as root through apt, the way CI runs), otherwise that one test says it is skipped.
xvfb:
	@command -v Xvfb >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing xvfb (apt)"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq xvfb >/dev/null) \
	      || echo "warning: could not install xvfb: the window test will be skipped"; \
	  else echo "warning: Xvfb not found and not root: the window test will be skipped"; fi; }

test: lint typecheck xvfb unit

bench: $(VENV)/.installed-bench
	$(BIN)/python bench/bench_filter_step.py

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .mypy_cache .ruff_cache
