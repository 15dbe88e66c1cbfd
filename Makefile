# sasa: build the FMUs, run the paper's scenarios, run the tests.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
SASA   := $(VENV)/bin/sasa
export OPENBLAS_NUM_THREADS ?= 1
export MPLBACKEND ?= Agg

.PHONY: all setup build paper paper-gs converged report test bench clean chromium ecos-deps docs robustness robustness-subset

## all: the main job: set up, build the FMUs, run the ten paper scenarios (implicit master,
## scenarios/stiff), two of them with Gauss-Seidel at 5e-5 s, the experiment-rate set, the
## sampled-data set (if scenarios/sampled exists), the open-loop checks, the references, the
## stability sweep and the robustness matrix's report subset with its linear table
## (results/robustness/; JOBS processes at once), then write results/report.md and report.html
JOBS ?= 2
SETS := experiment=scenarios/experiment sampled=scenarios/sampled openloop=scenarios/openloop
GS_RUNS := scenarios/paper/slewing_cfg1_delta1.toml scenarios/paper-short/tracking_cfg1_delta0.5.toml
# further couplings for the stability chart, SCHEME=LABEL (a scheme name of sasa.stability)
STABILITY_EXTRA ?=
# the FMUs the main job runs (the report names their kind): the native (C) ones of build/native
# when `sasa build` made them (a C compiler was found), else the pythonfmu ones of build/;
# FMU_DIR=build runs the pythonfmu ones anyway (decided after the build, by the job). Every
# set runs on the same kind, the open-loop checks' finite-element plant included (the native
# SasaPlant has discretisation = fem). The job runs the build (sasa build --if-stale: skipped
# when build/ holds the FMUs of these sources) with the tasks that need no FMUs beside it
FMU_DIR ?= auto
all:
	@mkdir -p results && date +%s.%N > results/.make_all_start
	@$(MAKE) --no-print-directory setup
	$(PY) -m sasa.study.mainjob run --out results --jobs $(JOBS) --sasa $(SASA) --paper scenarios/stiff \
	  $(addprefix --set ,$(SETS)) $(addprefix --gs ,$(GS_RUNS)) \
	  $(addprefix --stability-scheme ,$(STABILITY_EXTRA)) --t0-file results/.make_all_start \
	  --build-command "$(SASA) build --if-stale" --build $(FMU_DIR) --robustness
	@$(PY) -c "import time; print(f\"make all: {time.time() - float(open('results/.make_all_start').read()):.1f} s wall\")"

## report: rewrite results/report.md and results/report.html from results/
report: setup
	$(PY) -m sasa.study.mainjob report --out results

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip >/dev/null
	$(PY) -m pip install -e '.[test,interop,distributed,fmi3]'
	$(PY) -m sasa.stepper_kernel
	$(PY) -m sasa.closedloop_kernel
	$(PY) -m sasa.cosim.fixedstep
	$(MAKE) ecos-deps
	touch $@

## ecos-deps: what the ecospy wheel needs besides pip: the system library libtbb12
## (scripts/install-system-deps: apt-get when missing) and executable bits on its bundled binaries
ecos-deps:
	@scripts/install-system-deps libtbb12 || echo "ecos-deps: libtbb12 missing: the ecospy tests will be skipped"
	$(PY) -c "from sasa.interop.ecos import ensure_executables; ensure_executables()"

## setup: create .venv and install sasa with its dependencies
setup: $(VENV)/.installed

## build: write the pythonfmu FMUs into build/ and the native (C) ones into build/native/ (FMI 2.0)
## and build/native/fmi3/ (FMI 3.0); BUILD_FLAGS=--if-stale skips the build when build/ holds
## the FMUs of the current sources (sasa.fmi.stamp; the main job's own build, `make all`, does)
BUILD_FLAGS ?=
build: setup
	$(SASA) build $(BUILD_FLAGS)

## paper-gs: (opt-in, about 10 min) the ten paper scenarios with Gauss-Seidel at 5e-5 s into
## results/paper-gs/ (JOBS processes at once) and print the report table
paper-gs: build
	ls scenarios/paper/*.toml | xargs -P $(JOBS) -n 1 $(SASA) run --no-build --no-progress --out results/paper-gs
	$(SASA) report results/paper-gs

## paper: the paper scenarios with the implicit master (scenarios/stiff) into results/paper/
paper: build
	$(SASA) run --no-build --no-progress --out results/paper scenarios/stiff/*.toml
	$(SASA) report results/paper

## robustness: (opt-in, about 21 min at JOBS=2 on the 2-core VM) the full robustness matrix through the FMUs into
## results/robustness/ (robustness.csv, matrix.md, robustness.png; docs/robustness.md)
robustness: build
	$(SASA) robustness --no-build --jobs $(JOBS) --out results/robustness

## robustness-subset: the matrix's weakest cells (FE-8, d31 -20 % and the worst corner, state and
## noisy markers, both latencies, 100 Hz, every task and row) into results/robustness-subset/
robustness-subset: build
	$(SASA) robustness --no-build --subset worst --jobs $(JOBS) --out results/robustness-subset

## converged: (opt-in, about 15 min at JOBS=2) the design-model x metric scenarios of
## scenarios/converged (the N = 8 ones with the FMUs of build/n8) into results/converged/ and
## their outcome table beside the physics-level study (studies/converged/fmu_table.md)
converged: build
	$(SASA) build -N 8 -M 8 --no-native --out build/n8
	ls scenarios/converged/*.toml | xargs -P $(JOBS) -n 1 $(SASA) run --no-build --no-progress --out results/converged
	$(VENV)/bin/python studies/converged/fmu_table.py results/converged

## docs: rewrite docs/fmus.md (every FMU and variable) from the registry, sasa.fmi.registry
docs: setup
	$(PY) -m sasa.fmi.docs --out docs/fmus.md

## chromium: install the headless browser the HTML report test uses (Debian package; needs root)
chromium:
	scripts/install-system-deps chromium

## test: set up and run the test suite (scripts/install-system-deps adds valgrind where it can):
## the tests not marked serial on TEST_JOBS processes at once (pytest-xdist), then the serial ones
## (valgrind, wall-time assertions) alone; the FMUs are built once for both runs (SASA_TEST_FMUS)
TEST_JOBS ?= 2
test: setup
	@scripts/install-system-deps || echo "make test: valgrind missing: its memory-safety tests will skip"
	@export SASA_TEST_FMUS=$$(mktemp -d -t sasa-test-fmus.XXXXXX); trap 'rm -rf "$$SASA_TEST_FMUS"' EXIT; \
	echo "$(PY) -m pytest -q -n $(TEST_JOBS) --dist loadgroup -m 'not serial'"; \
	$(PY) -m pytest -q -n $(TEST_JOBS) --dist loadgroup -m "not serial"; parallel=$$?; \
	echo "$(PY) -m pytest -q -m serial"; \
	$(PY) -m pytest -q -m serial; serial=$$?; \
	[ $$parallel -eq 0 ] && [ $$serial -eq 0 ]

## bench: print the figures of the measurements in docs/measurements/ that a benchmark makes
## (each benchmark prints its command, date, machine, load and commit first; about 10 min)
bench: build
	$(PY) benchmarks/bench_physics.py
	$(PY) benchmarks/bench_fmus.py --fmus build
	$(PY) benchmarks/bench_stiff.py --all --fmus build
	$(PY) benchmarks/bench_sampled.py --fmus build
	$(PY) benchmarks/bench_native.py
	$(PY) benchmarks/bench_plant_dostep.py
	$(PY) benchmarks/agreement_native.py
	$(PY) benchmarks/bench_fem_plant_dostep.py --n 100 --rounds 40
	$(PY) benchmarks/agreement_native_fem.py
	$(PY) benchmarks/bench_controller_dostep.py --n 500 --rounds 5
	$(PY) benchmarks/bench_campaign.py --fmus build build/native --runs 100 --memory-runs 20

clean:
	rm -rf build results
