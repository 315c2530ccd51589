# The two commands: `make demo` and `make test`. Both create .venv themselves.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
OUT    ?= out

.PHONY: demo test lint typecheck layers unit bench clean xvfb docs mutate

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
	$(BIN)/python -m pip install --quiet -e '.[bench,fast,viz,distributed]'
	touch $@

$(VENV)/.installed-demo: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[viz,video,fast]'
	touch $@ $(VENV)/.installed

# The seed experiments, seen and judged: records, figures, GIFs, reports, a Monte Carlo
# batch; then, when there is a display, the window plays q2b.
demo: $(VENV)/.installed-demo
	$(BIN)/beliefsim presets
	@for s in q1 q2a q2b; do \
	  $(BIN)/beliefsim run $$s --seed 7 --out $(OUT)/$$s || exit 1; \
	  $(BIN)/beliefsim plot $(OUT)/$$s --out $(OUT)/$$s/figures >/dev/null || exit 1; \
	  $(BIN)/beliefsim animate $(OUT)/$$s --save $(OUT)/$$s/$$s.gif --fps 10 || exit 1; \
	  $(BIN)/beliefsim animate $(OUT)/$$s --save $(OUT)/$$s/$$s.mp4 --fps 15 --quiet || exit 1; \
	  $(BIN)/beliefsim report $(OUT)/$$s --out $(OUT)/$$s/report.html || exit 1; \
	done
	$(BIN)/beliefsim run q2b --seed 7 --set filter.process_noise_scale=4 --out $(OUT)/q2b-mistuned
	$(BIN)/beliefsim report $(OUT)/q2b $(OUT)/q2b-mistuned --out $(OUT)/q2b-compare.html
	$(BIN)/beliefsim run examples/plaza2/data --out $(OUT)/plaza2
	$(BIN)/beliefsim run examples/plaza2/data --set 'sensors[0].gate=1e-9' --set name=Plaza2-dead-reckoning --out $(OUT)/plaza2-dead-reckoning
	$(BIN)/beliefsim plot $(OUT)/plaza2 $(OUT)/plaza2-dead-reckoning --out $(OUT)/plaza2/figures >/dev/null
	$(BIN)/beliefsim animate $(OUT)/plaza2 --save $(OUT)/plaza2/plaza2.gif --fps 10 --speed 20 --quiet
	$(BIN)/beliefsim report $(OUT)/plaza2 $(OUT)/plaza2-dead-reckoning --out $(OUT)/plaza2/report.html
	$(BIN)/beliefsim run examples/plaza2/data --set 'sensors[0].estimate_landmarks=true' --set name=Plaza2-slam --out $(OUT)/plaza2-slam
	$(BIN)/beliefsim plot $(OUT)/plaza2-slam --out $(OUT)/plaza2-slam/figures >/dev/null
	$(BIN)/beliefsim mc q2b --runs 1000 --seed 0 --out $(OUT)/mc-q2b
	$(BIN)/beliefsim report $(OUT)/mc-q2b --out $(OUT)/mc-q2b/report.html
	$(BIN)/beliefsim run slam --seed 7 --out $(OUT)/slam
	$(BIN)/beliefsim run slam --seed 7 --set 'filter.jacobians="first_estimates"' --set name=slam-first-estimates --out $(OUT)/slam-first-estimates
	$(BIN)/beliefsim plot $(OUT)/slam $(OUT)/slam-first-estimates --out $(OUT)/slam/figures >/dev/null
	$(BIN)/beliefsim report $(OUT)/slam $(OUT)/slam-first-estimates --out $(OUT)/slam/report.html
	$(BIN)/beliefsim mc slam --runs 200 --seed 0 --out $(OUT)/mc-slam
	$(BIN)/beliefsim mc slam --runs 200 --seed 0 --set 'filter.jacobians="first_estimates"' --out $(OUT)/mc-slam-first-estimates
	$(BIN)/beliefsim plot $(OUT)/mc-slam $(OUT)/mc-slam-first-estimates --out $(OUT)/mc-slam-together >/dev/null
	$(BIN)/beliefsim run slam-clutter --seed 7 --out $(OUT)/slam-clutter
	$(BIN)/beliefsim plot $(OUT)/slam-clutter --out $(OUT)/slam-clutter/figures >/dev/null
	$(BIN)/beliefsim animate $(OUT)/slam-clutter --save $(OUT)/slam-clutter/slam-clutter.gif --fps 10 --quiet
	$(BIN)/beliefsim run examples/victoria-park/data --out $(OUT)/victoria-park
	$(BIN)/beliefsim plot $(OUT)/victoria-park --out $(OUT)/victoria-park/figures >/dev/null
	$(BIN)/beliefsim run examples/victoria-park/data/hidden-ids.toml --out $(OUT)/victoria-park-hidden
	$(BIN)/beliefsim plot $(OUT)/victoria-park-hidden --out $(OUT)/victoria-park-hidden/figures >/dev/null
	$(BIN)/beliefsim run examples/pendulum/data.toml --out $(OUT)/pendulum-data
	$(BIN)/beliefsim plot $(OUT)/pendulum-data --out $(OUT)/pendulum-data/figures >/dev/null
	@echo "wrote:"; find $(OUT) -maxdepth 2 -type f \( -name '*.gif' -o -name '*.mp4' -o -name '*.html' -o -name '*.json' -o -name '*.png' \) | sort
	@for d in $$(find $(OUT) -mindepth 2 -maxdepth 2 -type d -name figures | sort); do \
	  echo "$$d/: $$(ls $$d | grep -c '\.png$$') figures"; done
	@echo "building the compiled Monte Carlo engine once (numba's cache; one to two minutes the first time)"
	$(BIN)/beliefsim compile
	@if [ -n "$$DISPLAY$$WAYLAND_DISPLAY" ]; then $(BIN)/beliefsim animate $(OUT)/q2b $(OUT)/q2b-mistuned; \
	 else echo "no display: skipping the window (open $(OUT)/q2b/q2b.gif instead)"; fi

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check src tests bench examples
	$(BIN)/ruff format --check src tests bench examples

typecheck: $(VENV)/.installed-dev
	$(BIN)/mypy

# The floors (docs/ARCHITECTURE.md), as import-linter's layers contract in pyproject.toml.
layers: $(VENV)/.installed-dev
	$(BIN)/lint-imports

# The suite in random order (pytest-randomly; the seed is printed: `make unit
# RANDOMLY_SEED=N` repeats an order) over every core (pytest-xdist).
ifndef RANDOMLY_SEED
RANDOMLY_SEED := $(shell $(PYTHON) -c "import random; print(random.randrange(10**9))")
endif
unit: $(VENV)/.installed-dev
	@echo "test order: pytest-randomly seed $(RANDOMLY_SEED) (repeat it: make unit RANDOMLY_SEED=$(RANDOMLY_SEED))"
	SDL_VIDEODRIVER=dummy SDL_AUDIODRIVER=dummy MPLBACKEND=Agg $(BIN)/python -m pytest -q -n auto --dist loadgroup -p randomly --randomly-seed=$(RANDOMLY_SEED) --durations=20

# The window tests run the real pygame window under Xvfb and press its keys with
# xdotool; install both when missing (as root through apt, the way CI runs),
# otherwise those tests say they are skipped.
xvfb:
	@{ command -v Xvfb && command -v xdotool; } >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing xvfb and xdotool (apt)"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq xvfb xdotool >/dev/null) \
	      || echo "warning: could not install xvfb: the window test will be skipped"; \
	  else echo "warning: Xvfb not found and not root: the window test will be skipped"; fi; }

test: lint typecheck layers xvfb unit

# The documentation site (mkdocs.yml: the guide, the maths, the tutorials, the API
# reference) into build/site, strict: a broken link, anchor or reference fails it.
# tests/test_docs.py builds it too (so make test checks it).
docs: $(VENV)/.installed-dev
	NO_MKDOCS_2_WARNING=1 BELIEFSIM_DOCS_EXECUTE=true $(BIN)/mkdocs build --strict
	@echo "documentation: build/site/index.html"

# Mutation testing (mutmut; [tool.mutmut] in pyproject.toml says what and with which
# tests), outside `make test`: hours on two cores for everything (models/ alone, 2,560
# mutants, took about two hours), so MUTANTS picks a part: `make mutate
# MUTANTS='beliefsim.filters*'`. The survivors are listed at the end (`.venv/bin/mutmut
# show NAME` shows one).
MUTANTS ?=
mutate: $(VENV)/.installed-dev
	$(BIN)/python -m pip install --quiet -e '.[dev,mutate]'
	SDL_VIDEODRIVER=dummy MPLBACKEND=Agg $(BIN)/mutmut run --max-children 2 $(foreach m,$(MUTANTS),'$(m)') || true
	$(BIN)/mutmut results

bench: $(VENV)/.installed-bench
	$(BIN)/python bench/bench_filter_step.py
	$(BIN)/python bench/bench_engine.py
	SDL_VIDEODRIVER=dummy $(BIN)/python bench/bench_render.py
	$(BIN)/python bench/readme_figures.py
	$(BIN)/python bench/bench_sweep.py
	$(BIN)/python bench/bench_slam.py
	$(BIN)/python bench/bench_association.py
	$(BIN)/python bench/bench_victoria.py

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .mypy_cache .ruff_cache
