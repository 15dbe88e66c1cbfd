# sasa: build the FMUs, run the paper's scenarios, run the tests.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
SASA   := $(VENV)/bin/sasa
export OPENBLAS_NUM_THREADS ?= 1
export MPLBACKEND ?= Agg

.PHONY: all setup build paper test bench clean ecos-deps

## all: set up, build the FMUs and run every paper scenario into results/ (the main job)
all: paper

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip >/dev/null
	$(PY) -m pip install -e '.[test,interop,distributed,fmi3]'
	$(PY) -m sasa.stepper_kernel
	$(MAKE) ecos-deps
	touch $@

## ecos-deps: what the ecospy wheel needs besides pip (issue 13): the system library libtbb12
## (scripts/install-system-deps: apt-get when missing) and executable bits on its bundled binaries
ecos-deps:
	@scripts/install-system-deps libtbb12 || echo "ecos-deps: libtbb12 missing: the ecospy tests will be skipped"
	$(PY) -c "from sasa.cosim.ecos import ensure_executables; ensure_executables()"

## setup: create .venv and install sasa with its dependencies
setup: $(VENV)/.installed

## build: write the pythonfmu FMUs into build/ and the native (C) ones into build/native/ (FMI 2.0)
## and build/native/fmi3/ (FMI 3.0)
build: setup
	$(SASA) build

## paper: run the paper's scenarios into results/ (JOBS processes at once) and print the report table
JOBS ?= 2
# the FMUs the main job runs: the native (C) ones when `sasa build` made them (a C compiler was
# found), else the pythonfmu ones
FMU_DIR = $(if $(wildcard build/native/SasaPlant.fmu),build/native,build)
paper: build
	@echo "sasa: paper scenarios with the $(if $(findstring native,$(FMU_DIR)),native (C),pythonfmu) FMUs of $(FMU_DIR)/"
	ls scenarios/paper/*.toml | xargs -P $(JOBS) -n 1 $(SASA) run --no-build --build-dir $(FMU_DIR) --out results
	$(SASA) report results

## test: set up and run the test suite (scripts/install-system-deps adds valgrind where it can)
test: setup
	@scripts/install-system-deps || echo "make test: valgrind missing: its memory-safety tests will skip"
	$(PY) -m pytest -q

## bench: print the performance figures quoted in the README
bench: build
	$(PY) benchmarks/bench_physics.py
	$(PY) benchmarks/bench_fmus.py --fmus build
	$(PY) benchmarks/bench_stiff.py --all --fmus build

clean:
	rm -rf build results
