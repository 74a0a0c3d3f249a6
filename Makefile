# quadjax: `make train` and `make test` set themselves up on a fresh clone.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# The hash-pinned lock of the whole dependency set (CPU, Python 3.11); `make lock` refreshes both.
LOCK   ?= locks/cpu-py311.txt
UV     ?= uv

PRESET ?= $(shell nvidia-smi -L >/dev/null 2>&1 && echo gpu || echo cpu)
STEPS  ?=
RUN_DIR ?= runs/$(PRESET)
CKPT   ?= $(RUN_DIR)
TRIALS ?= 50

.PHONY: setup lock gpu-wheels train eval test lint bench sweep mjcf gpu-run clean

setup: $(STAMP)

$(STAMP): pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --require-hashes --no-deps -r $(LOCK)
	$(PY) -m pip install -q --no-deps -e .
	$(PY) -m pip check
	touch $(STAMP)

# Re-resolve both locks from pyproject.toml's ranges (needs uv: `pip install uv`). The GPU lock is
# for the offline CUDA host (Python 3.12, jax 0.11.2 preinstalled); tools/fetch_gpu_wheels.sh reads it.
lock:
	$(UV) pip compile pyproject.toml --extra dev --python-version 3.11 \
	  --python-platform x86_64-manylinux_2_28 --generate-hashes --no-header -o locks/cpu-py311.txt
	$(UV) pip compile pyproject.toml --python-version 3.12 --python-platform x86_64-manylinux_2_28 \
	  --generate-hashes --no-header -c locks/gpu-constraints.txt -o locks/gpu-py312.txt

# On a networked machine: the wheels the offline CUDA host lacks, at the GPU lock's versions and
# hashes, into .whl/ (then `. tools/gpu_env.sh` on the host). Needs only python3 and pip.
gpu-wheels:
	tools/fetch_gpu_wheels.sh $(ARGS)

train: $(STAMP)
	$(PY) -m quadjax.train --preset $(PRESET) --run-dir $(RUN_DIR) $(if $(STEPS),--total-steps $(STEPS)) $(ARGS)

eval: $(STAMP)
	$(PY) -m quadjax.eval $(CKPT) $(ARGS)

bench: $(STAMP)
	$(PY) -m quadjax.bench $(ARGS)

sweep: $(STAMP)
	$(PY) -m quadjax.sweep --trials $(TRIALS) $(ARGS)

# All GPU work in one command, on the CUDA host (docs/benchmarks.md): make gpu-run OUT=DIR
gpu-run:
	bash tools/gpu_run.sh $(OUT) $(ARGS)

mjcf: $(STAMP)
	$(PY) -m quadjax.model.convert

test: $(STAMP)
	$(PY) -m pytest $(ARGS)

lint: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
