# Two commands: `make run` (build the dataset from the built-in sample) and `make test`.
VENV    ?= .venv
PYTHON  ?= python3
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed

# State in one folder, APFD_HOME (default: this checkout; `apfd home` prints its folders), whatever the
# working folder. The apfd commands point Prefect there themselves; the server, the worker and `prefect
# deploy` get the same environment from `apfd home --env` (Prefect's home, results, telemetry off).
export PREFECT_SERVER_ANALYTICS_ENABLED := false
PREFECT_ENV = eval "$$($(BIN)/apfd home --env)" &&

.PHONY: run test lint install models models-check transcription-model transcription-model-check transkun-model transkun-model-check transcription-eval eval-synthetic bench bench-refresh bench-mediapipe-env fuzz server worker deploy clean \
        fingering-model fingering-check fingering-table hands-model hands-check

$(STAMP): pyproject.toml requirements.lock
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -c requirements.lock -e '.[dev,train]'
	touch $@

install: $(STAMP)

run: $(STAMP)
	$(BIN)/apfd build

# Test files run on up to 4 worker processes (one a core): many tests wait on Prefect servers and
# subprocesses, so two workers on two cores halve the wall time. `pytest` alone runs them in one process.
test: $(STAMP)
	$(BIN)/pytest -q -n auto --maxprocesses 4 --dist loadfile

lint: $(STAMP)
	$(BIN)/ruff check --select F,E9 src flows tasks tests bench scripts models

# Re-create models/*.onnx from the pinned MediaPipe wheel (needs the `export` extra).
models: $(STAMP)
	$(BIN)/pip install -q -c requirements.lock -e '.[dev,train,export]'
	$(BIN)/python models/export_onnx.py

models-check: $(STAMP)
	$(BIN)/pip install -q -c requirements.lock -e '.[dev,train,export]'
	$(BIN)/python models/export_onnx.py --check

# Re-create models/transcription/ from the pinned basic-pitch wheel (pip only; the file is ONNX already).
transcription-model: $(STAMP)
	$(BIN)/python models/export_transcription.py

transcription-model-check: $(STAMP)
	$(BIN)/python models/export_transcription.py --check

# Re-create models/transkun/ from the pinned transkun wheel (needs the `transkun-export` extra: torch, onnx).
transkun-model: $(STAMP)
	$(BIN)/pip install -q -c requirements.lock -e '.[dev,transkun-export]'
	$(BIN)/python models/export_transkun.py

transkun-model-check: $(STAMP)
	$(BIN)/pip install -q -c requirements.lock -e '.[dev,transkun-export]'
	$(BIN)/python models/export_transkun.py --check

# Note-onset F1 of the transcription on Bach's audio and rendered PIG pieces (needs fluidsynth, fluid-soundfont-gm).
transcription-eval: $(STAMP)
	$(BIN)/python scripts/transcription_eval.py

clean:
	rm -rf .prefect .apfd-cache data

# Accuracy on rendered performances with known fingering (several seeds, no offset hint).
eval-synthetic: $(STAMP)
	scripts/eval_synthetic.sh 20 1 2 3

# A local Prefect server on loopback, a process worker, and the deployments of deploy/prefect.yaml.
PREFECT_PORT ?= 4200
SERVER_API   := http://127.0.0.1:$(PREFECT_PORT)/api

# Its database: SQLite in APFD_HOME/.prefect by default; PostgreSQL when PREFECT_API_DATABASE_CONNECTION_URL
# says so (postgresql+asyncpg://..., docs/service.md).
server: $(STAMP)
	$(PREFECT_ENV) PREFECT_SERVER_UI_API_URL=$${PREFECT_SERVER_UI_API_URL:-$(SERVER_API)} \
	  $(BIN)/prefect server start --host 127.0.0.1 --port $(PREFECT_PORT)

worker: $(STAMP)
	$(PREFECT_ENV) PREFECT_API_URL=$(SERVER_API) $(BIN)/prefect worker start --pool apfd-process --type process

deploy: $(STAMP)
	$(PREFECT_ENV) PREFECT_API_URL=$(SERVER_API) $(BIN)/prefect work-pool create apfd-process --type process --overwrite
	$(PREFECT_ENV) PREFECT_API_URL=$(SERVER_API) APFD_REPO=$(CURDIR) $(BIN)/prefect --no-prompt deploy --prefect-file deploy/prefect.yaml --all

# Speed and memory: per-stage times, frames/s, real-time factor, peak RSS, decode-only and
# MediaPipe Hands frames/s on the same files; dataset commit and query times.
bench: $(STAMP)
	$(BIN)/python bench/run.py
	$(BIN)/python bench/landmark_batch.py

# Incremental refresh, whole commands: `apfd build` of 20 synthetic videos, `apfd refresh` with 1 new
# video, `apfd build` with nothing new (no version); with the temporary server and with a running
# `prefect server`; prints the times and the refresh / full ratios, writes bench/out/refresh.json.
bench-refresh: $(STAMP)
	$(BIN)/python bench/refresh.py

# Optional: MediaPipe 0.10.14 in its own venv (it pins numpy < 2), for the comparison in `make bench`.
bench-mediapipe-env:
	$(PYTHON) -m venv .venv-mediapipe
	.venv-mediapipe/bin/pip install -q "mediapipe==0.10.14" "numpy<2"

# Long property-test run of the MIDI reader, catalog parser, notes contract, score formats, folder settings,
# corrections files and command lines. Each example is bounded by its test; the suite's 10-minute limit a
# test is not meant for 5,000 of them (the MusicXML property alone takes ~10 minutes on two cores).
fuzz: $(STAMP)
	APFD_FUZZ_EXAMPLES=5000 $(BIN)/pytest -q --timeout 3600 tests/test_fuzz.py tests/test_fuzz_scores.py tests/test_fuzz_inputs.py

# Fingering prediction (docs/fingering.md): re-create models/fingering/ from ../shared/data/pig
# (the `train` extra: JAX + optax on the CPU), retrain and compare byte for byte, or print the results table.
fingering-model: $(STAMP)
	OMP_NUM_THREADS=2 $(BIN)/apfd fingering train --out models/fingering

fingering-check: $(STAMP)
	OMP_NUM_THREADS=2 $(BIN)/apfd fingering train --out .apfd-cache/fingering-check
	cmp .apfd-cache/fingering-check/fingering.npz models/fingering/fingering.npz

fingering-table: $(STAMP)
	OMP_NUM_THREADS=2 $(BIN)/python scripts/fingering_table.py

# The hand separator for one-track MIDI / one-staff scores (models/fingering/hands.npz + hands.json),
# trained on PIG 031-150's hands; the check retrains and compares byte for byte.
hands-model: $(STAMP)
	OMP_NUM_THREADS=2 $(BIN)/apfd fingering train-hands --out models/fingering

hands-check: $(STAMP)
	OMP_NUM_THREADS=2 $(BIN)/apfd fingering train-hands --out .apfd-cache/hands-check
	cmp .apfd-cache/hands-check/hands.npz models/fingering/hands.npz
