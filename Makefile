# gxprob: every target bootstraps .venv when it is missing (Python 3.11, pip; torch 2.13.0 CPU first).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: test lint bench demo docs clean venv

venv: $(STAMP)

$(STAMP): pyproject.toml
	@if ! ldconfig -p 2>/dev/null | grep -q libusb-1.0.so.0; then \
		echo "installing libusb-1.0-0 (open3d needs it)"; \
		(apt-get update -qq && apt-get install -y -qq libusb-1.0-0) || \
		(sudo apt-get update -qq && sudo apt-get install -y -qq libusb-1.0-0); \
	fi
	@if ! command -v chromium >/dev/null 2>&1 || ! command -v chromedriver >/dev/null 2>&1; then \
		echo "installing chromium and chromium-driver (the studio's browser test needs them)"; \
		(apt-get update -qq && apt-get install -y -qq chromium chromium-driver) || \
		(sudo apt-get update -qq && sudo apt-get install -y -qq chromium chromium-driver) || \
		echo "no chromium: the studio's browser test will skip"; \
	fi
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e '.[dev,docs,ray,postgres,ros,viz,service,studio]'
	@touch $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python -m tests.benchmarks

demo: $(STAMP)
	$(BIN)/gxprob demo

docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

clean:
	rm -rf build dist *.egg-info site .pytest_cache
