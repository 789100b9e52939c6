# One set-up for everything: a virtual environment with every package editable and pinned deps.
#   make pipeline   run the main job on the embedded default (no dataset, no network, no GPU)
#   make test       run the test suite
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
PKGS := src/deder_msgs_py src/deder_kg_node src/deder_reasoner_node src/deder_planner_node training
# Discovery never leaves this machine; each run picks its own domain unless one is given.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= $(shell $(PYTHON) -c "import random; print(random.randint(1, 100))")
export HF_HUB_OFFLINE := 1
export TRANSFORMERS_OFFLINE := 1
OUT ?= runs/default

.PHONY: setup pipeline test bench clean

setup: $(STAMP)

$(STAMP): requirements.txt requirements-nodeps.txt $(foreach p,$(PKGS),$(p)/setup.py)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -r requirements.txt
	$(BIN)/pip install --quiet --no-deps -r requirements-nodeps.txt
	$(BIN)/pip install --quiet --no-deps $(foreach p,$(PKGS),-e $(p))
	touch $(STAMP)

pipeline: setup
	$(BIN)/deder pipeline --out $(OUT)

test: setup
	$(BIN)/python -m pytest -q tests src

bench: setup
	for b in benchmarks/*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) runs .pytest_cache
