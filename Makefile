# One set-up for everything: a virtual environment with every package editable and pinned deps.
#   make pipeline   run the main job on the embedded default (no dataset, no network, no GPU)
#   make test       run the test suite
#   make lint       ruff over the whole tree (settings in pyproject.toml) and the import contract (docs/architecture.md)
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
INTERFACES := $(VENV)/.interfaces
IFACE_SRC := src/deder_interfaces
IFACE_BUILD := build/deder_interfaces
PREFIX := $(abspath $(VENV))
PKGS := src/deder_msgs_py src/deder_task src/deder_pretrained src/deder_ros_common src/deder_kg_node src/deder_reasoner_node src/deder_planner_node src/deder_bringup training
# Discovery never leaves this machine; each run picks its own domain unless one is given.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= $(shell $(PYTHON) -c "import random; print(random.randint(1, 100))")
export HF_HUB_OFFLINE := 1
export TRANSFORMERS_OFFLINE := 1
OUT ?= runs/default

.PHONY: setup pipeline test lint bench clean

setup: $(STAMP) $(INTERFACES)

$(STAMP): requirements.txt requirements-nodeps.txt $(foreach p,$(PKGS),$(p)/setup.py)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -r requirements.txt
	$(BIN)/pip install --quiet --no-deps -r requirements-nodeps.txt
	$(BIN)/pip install --quiet --no-deps $(foreach p,$(PKGS),-e $(p))
	touch $(STAMP)

# deder_interfaces (typed messages, services, the task action) is an ament_cmake package: built with the
# PyPI ROS toolchain and Debian's cmake + gcc, installed into the venv's prefix, where the ROS wheels
# already look for libraries (<venv>/lib) and Python finds the generated package (site-packages).
$(INTERFACES): $(STAMP) $(IFACE_SRC)/CMakeLists.txt $(IFACE_SRC)/package.xml $(wildcard $(IFACE_SRC)/*/*.msg $(IFACE_SRC)/*/*.srv $(IFACE_SRC)/*/*.action)
	@command -v cmake >/dev/null && command -v g++ >/dev/null || \
	  { echo "make setup: building deder_interfaces needs cmake and a C++ compiler (Debian: apt-get install cmake g++)"; exit 1; }
	rm -rf $(IFACE_BUILD) && mkdir -p $(dir $(IFACE_BUILD))
	AMENT_PREFIX_PATH=$(PREFIX) CMAKE_PREFIX_PATH=$(PREFIX) PATH=$(PREFIX)/bin:$$PATH \
	  cmake -S $(IFACE_SRC) -B $(IFACE_BUILD) -DCMAKE_INSTALL_PREFIX=$(PREFIX) -DBUILD_TESTING=OFF \
	  -DPython3_EXECUTABLE=$(PREFIX)/bin/python -DCMAKE_BUILD_TYPE=Release --log-level=WARNING > $(IFACE_BUILD).log 2>&1 \
	  || { tail -30 $(IFACE_BUILD).log; exit 1; }
	AMENT_PREFIX_PATH=$(PREFIX) PATH=$(PREFIX)/bin:$$PATH cmake --build $(IFACE_BUILD) -j 2 >> $(IFACE_BUILD).log 2>&1 \
	  || { tail -30 $(IFACE_BUILD).log; exit 1; }
	cmake --install $(IFACE_BUILD) >> $(IFACE_BUILD).log 2>&1 || { tail -30 $(IFACE_BUILD).log; exit 1; }
	$(BIN)/python -c "from deder_interfaces.msg import KnowledgeGraph; from deder_interfaces.action import RunTask"
	touch $@

pipeline: setup
	$(BIN)/deder pipeline --out $(OUT)

test: setup
	$(BIN)/python -m pytest -q tests src

lint: setup
	$(BIN)/ruff check src training tests benchmarks tools
	$(BIN)/python -m pytest -q tests/test_layering.py

bench: setup
	for b in benchmarks/*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) runs build .pytest_cache
