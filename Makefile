# The two entry points of the README. Each creates .venv on first use.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

export MUJOCO_GL ?= egl
# Two simulation threads own the cores; torch's OpenMP spin-wait would fight them.
export OMP_WAIT_POLICY ?= PASSIVE

.PHONY: smoke train test install bench clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

smoke: $(STAMP)
	$(PY) -m eama.train experiment=smoke $(ARGS)

train: $(STAMP)
	$(PY) -m eama.train $(ARGS)

test: $(STAMP)
	$(VENV)/bin/ruff check eama tests experiments
	$(PY) -m pytest -q $(ARGS)

bench: $(STAMP)
	$(PY) -m eama.bench env scenario=3a2b num_envs=1024

clean:
	rm -rf $(VENV) *.egg-info
