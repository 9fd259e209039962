# us — the two front-door commands are `make demo` and `make test`.
# One cargo target dir (./target) serves cargo, clippy and maturin alike.

SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
export CARGO_TARGET_DIR ?= $(CURDIR)/target
export PYTHONHASHSEED := 0
SCALE ?= default

.PHONY: setup venv build py-bindings test lint cargo-test pytest bench soak fuzz demo clean clean-runs lerobot test-lerobot

## setup: Python venv at .venv with the training stack, the Rust build, and the us_py bindings (idempotent)
setup: venv build py-bindings

venv: $(VENV)/.installed

$(VENV)/.installed: python/train/pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -e "python/train[dev]"
	touch $@

build:
	cargo build --workspace --bins

py-bindings: venv
	VIRTUAL_ENV=$(CURDIR)/$(VENV) PATH=$(CURDIR)/$(VENV)/bin:$$PATH \
	  $(VENV)/bin/maturin develop -q --manifest-path crates/us_py/Cargo.toml

## lerobot: a second venv, .venv-lerobot, with `lerobot` (it pins its own torch) and us_train +
## us_py, for `us-train export-dataset --format lerobot` and LeRobot's own tools (optional)
LEROBOT_VENV := .venv-lerobot
# The bindings every time, as py-bindings does for .venv (cargo rebuilds only what changed).
lerobot: $(LEROBOT_VENV)/.installed
	VIRTUAL_ENV=$(CURDIR)/$(LEROBOT_VENV) PATH=$(CURDIR)/$(LEROBOT_VENV)/bin:$$PATH \
	  $(VENV)/bin/maturin develop -q --manifest-path crates/us_py/Cargo.toml

$(LEROBOT_VENV)/.installed: python/train/pyproject.toml | venv
	test -x $(LEROBOT_VENV)/bin/python || python3 -m venv $(LEROBOT_VENV)
	$(LEROBOT_VENV)/bin/pip install -q --upgrade pip
	$(LEROBOT_VENV)/bin/pip install -q "lerobot==0.4.4" "mcap>=1.2" "matplotlib>=3.8" "pytest>=8"
	$(LEROBOT_VENV)/bin/pip install -q --no-deps -e python/train
	touch $@

## test-lerobot: our dataset in LeRobot's loader and its training script (not part of `make test`)
test-lerobot: lerobot
	HF_HUB_OFFLINE=1 $(LEROBOT_VENV)/bin/python -m pytest -q tests/lerobot

## lint: rustfmt, clippy (warnings are errors), ruff
lint: venv
	cargo fmt --all --check
	cargo clippy --workspace --all-targets -- -D warnings
	$(VENV)/bin/ruff check python tests bench
	$(VENV)/bin/ruff format --check python tests bench

cargo-test:
	cargo test --workspace

pytest: venv py-bindings build
	$(PY) -m pytest -q python tests

## test: everything CI runs
test: lint cargo-test pytest

## bench: every benchmark; writes bench/results.json
bench: setup
	$(PY) bench/collect.py

## soak: the force limit under 1,000,000 servo ticks of random accepted configs and adversarial actions
soak:
	cargo run -q -p us_sim --example soak_force_limit -- --ticks 1000000

## fuzz: the property/fuzz targets (MCAP reading and inspect, URDF and config loading, the force limit) with 20,000 cases each
fuzz:
	PROPTEST_CASES=20000 cargo test -p us_log --test fuzz_mcap
	PROPTEST_CASES=20000 cargo test -p us_core --test fuzz_inputs -- --nocapture
	PROPTEST_CASES=2000 cargo test -p us_sim --test force_limit

## demo: the main job, end to end (record -> train -> evaluate -> report/index.md); SCALE=default|paper;
## PEERS=1 adds the peer benchmark (LeRobot's ACT and Diffusion Policy, textbook DAgger; bench/experiments/peers.sh);
## BREATHING=1 the 10 Hz free-breathing policy (issue #16; ~2.5 h on 2 cores; bench/experiments/breathing_demo.sh)
demo: setup
	$(PY) -m us_train.demo --scale $(SCALE)
	if [ "$(PEERS)" = 1 ]; then \
	  $(MAKE) lerobot && DEMO_RUN=runs/demo/$(SCALE) bench/experiments/peers.sh && \
	  $(PY) -m us_train.report --run runs/demo/$(SCALE) --out report; fi
	if [ "$(BREATHING)" = 1 ]; then \
	  DEMO_RUN=runs/demo/$(SCALE) bench/experiments/breathing_demo.sh && \
	  $(PY) -m us_train.report --run runs/demo/$(SCALE) --out report; fi

## clean-runs: free the disk that finished experiments (runs/exp*) hold in their DAgger and
## post-opt rounds' episodes (~90 MB a round; kept for analysis only): weights, evaluations, logs stay
clean-runs:
	find runs -path 'runs/exp*' -name results.json -printf '%h\n' | while read -r d; do \
	  rm -rf "$$d"/round[0-9][0-9]; done
	df -h runs

clean:
	cargo clean
	rm -rf $(VENV) $(LEROBOT_VENV)
