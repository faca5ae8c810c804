# One-command setup: `make demo` and `make test` create .venv and install uwcalib on first use.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.uwcalib-installed.stamp
DATA ?= $(or $(UWCALIB_DATA),../shared/data)
DEMO_SET := $(DATA)/opencv-samples-chessboard-9x6/left

.PHONY: demo test bench clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -n 2 -q

demo: $(STAMP)
	@if [ -d "$(DEMO_SET)" ]; then \
	  mkdir -p results/demo && \
	  $(VENV)/bin/uwcalib calibrate "$(DEMO_SET)" --pattern 9x6 --square 1 --optimizer orsma \
	    --iterations 500 --seed 0 --output results/demo/calib.yaml --json results/demo/calib.json; \
	else \
	  echo "make demo: no demo images at $(DEMO_SET); set UWCALIB_DATA to the folder holding" \
	       "opencv-samples-chessboard-9x6, or run: $(VENV)/bin/uwcalib calibrate IMAGES_DIR --pattern COLSxROWS --square SIZE" >&2; \
	  exit 2; \
	fi

# mealpy/opfunu are GPL peers, benchmark-only; --no-deps keeps numpy>=2 for OpenCV
bench: $(STAMP)
	$(PY) -m pip install --quiet -e '.[test,bench]'
	$(PY) -m pip install --quiet --no-deps 'mealpy==3.0.3' 'opfunu==1.0.4'
	$(PY) benchmarks/bench_speed.py
	$(PY) benchmarks/bench_functions.py

clean:
	rm -rf $(VENV) results .pytest_cache
