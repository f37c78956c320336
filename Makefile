# Two commands: `make run` (build the dataset from the built-in sample) and `make test`.
VENV    ?= .venv
PYTHON  ?= python3
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed

# Embedded Prefect: ephemeral API, state inside the working directory, no telemetry.
export PREFECT_HOME ?= $(CURDIR)/.prefect
export PREFECT_SERVER_ANALYTICS_ENABLED := false
export PREFECT_LOCAL_STORAGE_PATH ?= $(CURDIR)/.apfd-cache/results
export PREFECT_RESULTS_PERSIST_BY_DEFAULT := true

.PHONY: run test install models models-check eval-synthetic clean

$(STAMP): pyproject.toml requirements.lock
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -c requirements.lock -e '.[dev]'
	touch $@

install: $(STAMP)

run: $(STAMP)
	$(BIN)/apfd build

test: $(STAMP)
	$(BIN)/pytest -q

# Re-create models/*.onnx from the pinned MediaPipe wheel (needs the `export` extra).
models: $(STAMP)
	$(BIN)/pip install -q -c requirements.lock -e '.[dev,export]'
	$(BIN)/python models/export_onnx.py

models-check: $(STAMP)
	$(BIN)/pip install -q -c requirements.lock -e '.[dev,export]'
	$(BIN)/python models/export_onnx.py --check

clean:
	rm -rf .prefect .apfd-cache data

# Accuracy on rendered performances with known fingering (several seeds, no offset hint).
eval-synthetic: $(STAMP)
	scripts/eval_synthetic.sh 20 1 2 3
