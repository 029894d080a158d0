# Two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-slow test-all venv cv410-venv ulvenv clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[dev,export,openvino]"
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/harvest demo

# Fast suite (slow tests deselected); `make test-all` runs everything. -rs lists every skipped test with
# its reason (e.g. the ultralytics-venv tests without `make ulvenv`), so CI output says what did not run.
test: $(STAMP)
	$(BIN)/python -m pytest -q -rs -m "not slow"

# Only the slow tests (tiny end-to-end demo, paper-sized LSTM, perception reproduction, ...).
test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -rs -m slow

test-all: $(STAMP)
	$(BIN)/python -m pytest -q -rs

# OpenCV 4.10 (Ubuntu 24.04 / ROS 2 Jazzy's version) in its own venv, for the slow test that runs every
# exported ONNX file through it (tests/export/test_opencv_parity.py; HARVEST_CV410_PYTHON points elsewhere).
CV410 ?= /work/cv410
cv410-venv:
	test -x $(CV410)/bin/python || $(PYTHON) -m venv $(CV410)
	$(CV410)/bin/pip install -q opencv-python-headless==4.10.0.84 numpy onnxruntime

# ultralytics (AGPL, never imported by the toolkit) in its own venv, for the comparison benchmarks
# (benchmarks/compare_ultralytics.py, real_data.py, export_latency.py, latency.py) and the slow tests that
# time or train against it (they skip, with the reason, when this venv is absent); onnx/onnxslim/openvino let it export
ULVENV ?= /work/ulvenv
ulvenv:
	test -x $(ULVENV)/bin/python || $(PYTHON) -m venv $(ULVENV)
	$(ULVENV)/bin/pip install -q torch==2.14.1 torchvision==0.29.1 "ultralytics==8.4.190" onnx onnxruntime onnxslim openvino==2026.5.1

clean:
	rm -rf $(VENV) runs .pytest_cache .hypothesis
