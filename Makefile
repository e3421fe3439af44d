# The two entry points of the README. Each creates .venv on first use.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
# The tests also cover physics.backend=warp, so `make test` adds the gpu extra (~150 MB, no CUDA
# libraries); training on the CPU needs only dev. TEST_EXTRAS=dev skips the warp tests.
TEST_EXTRAS ?= dev,gpu
comma := ,
TEST_STAMP := $(VENV)/.installed-$(subst $(comma),-,$(TEST_EXTRAS))-stamp
# BenchMARL, installed alone (docs/outside-trainers.md)
BENCHMARL := $(VENV)/.benchmarl-stamp
# pytest workers (pytest-xdist): most tests are single-threaded (imports, subprocesses, small models), so
# two workers use both cores of the 2-core CI machine; --dist loadfile keeps a file's module fixtures on
# one worker (built once; session fixtures are built once per worker). TEST_WORKERS=0 runs in one process.
TEST_WORKERS ?= 2

export MUJOCO_GL ?= egl
# Two simulation threads own the cores; torch's OpenMP spin-wait would fight them.
export OMP_WAIT_POLICY ?= PASSIVE

.PHONY: smoke train test install bench benchmarl clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt -e '.[dev]'
	touch $(STAMP)

$(TEST_STAMP): $(STAMP)
	$(PY) -m pip install -q -c constraints.txt -e '.[$(TEST_EXTRAS)]'
	touch $(TEST_STAMP)

install: $(STAMP)

smoke: $(STAMP)
	$(PY) -m eama.train experiment=smoke $(ARGS)

train: $(STAMP)
	$(PY) -m eama.train $(ARGS)

test: $(TEST_STAMP) $(BENCHMARL)  # the suite also runs the BenchMARL path (docs/outside-trainers.md)
	$(VENV)/bin/ruff check eama tests experiments notebooks
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile $(ARGS)

bench: $(STAMP)
	$(PY) -m eama.bench env scenario=3a2b num_envs=1024

# Optional: BenchMARL 1.5.2 without its declared deps (torchrl<0.12 would replace eama's torch/torchrl);
# docs/outside-trainers.md
$(BENCHMARL): $(STAMP) constraints.txt
	$(PY) -m pip install -q --no-deps -c constraints.txt benchmarl
	touch $(BENCHMARL)

benchmarl: $(BENCHMARL)

clean:
	rm -rf $(VENV) *.egg-info
