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

## build: write SasaPlant.fmu, SasaController.fmu, SasaReference.fmu into build/
build: setup
	$(SASA) build

## paper: run the paper's scenarios into results/ (JOBS processes at once) and print the report table
JOBS ?= 2
paper: build
	ls scenarios/paper/*.toml | xargs -P $(JOBS) -n 1 $(SASA) run --no-build --out results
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
