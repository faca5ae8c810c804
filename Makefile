# One-command setup: `make demo` and `make test` create .venv and install uwcalib on first use.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.uwcalib-installed.stamp

.PHONY: demo test bench clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -n 2 -q

# the embedded synthetic underwater set (rendered once into the user cache), every optimiser,
# errors against ground truth
demo: $(STAMP)
	$(VENV)/bin/uwcalib demo

# mealpy/opfunu are GPL peers, benchmark-only; --no-deps keeps numpy>=2 for OpenCV
bench: $(STAMP)
	$(PY) -m pip install --quiet -e '.[test,bench]'
	$(PY) -m pip install --quiet --no-deps 'mealpy==3.0.3' 'opfunu==1.0.4'
	$(PY) benchmarks/bench_speed.py
	$(PY) benchmarks/bench_functions.py
	$(PY) benchmarks/bench_housings.py --part speed

clean:
	rm -rf $(VENV) results .pytest_cache
