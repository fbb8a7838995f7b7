# Two entry points for a fresh machine: `make demo` and `make test`.
# Both create .venv, install the pinned dependencies and build msgs/ into it,
# and do nothing of that again while its inputs are unchanged.

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
DATA ?= $(abspath ../shared/data)
DEMO_DIR ?= out/demo
MSG_SOURCES := $(wildcard msgs/*/CMakeLists.txt msgs/*/package.xml msgs/*/msg/*.msg msgs/*/srv/*.srv) msgs/build.py

export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export KINESTREAM_DATA := $(DATA)

.PHONY: all setup demo test bench lint clean chromium iproute2

all: test

$(VENV)/.deps: requirements.lock
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps -r requirements.lock
	touch $@

$(VENV)/.msgs: $(VENV)/.deps $(MSG_SOURCES)
	mkdir -p build
	$(PY) msgs/build.py --venv $(VENV) --build-dir build > build/msgs.log 2>&1 || { tail -40 build/msgs.log; exit 1; }
	touch $@

$(VENV)/.kinestream: $(VENV)/.msgs pyproject.toml
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	touch $@

setup: $(VENV)/.kinestream

WALK := $(DATA)/opensim/gait2392_id
CUSTOM_RUN := $(DATA)/custom/SideStep_Processed

demo: setup
	mkdir -p $(DEMO_DIR)
	$(PY) -m kinestream.launch.replay_c3d --c3d $(DATA)/custom/ChgtDirection04.c3d --rate 0 \
		--record $(DEMO_DIR)/ChgtDirection04_$$(date +%Y%m%d_%H%M%S) --summary
	$(PY) -m kinestream.launch.gait_pipeline --model $(WALK)/OutputReference/subject01_simbody.osim \
		--coordinates $(WALK)/subject01_walk1_ik.mot --grf $(WALK)/subject01_walk1_grf.mot \
		--loads $(WALK)/subject01_walk1_grf.xml --rate 0 \
		--record $(DEMO_DIR)/subject01_walk1_id_$$(date +%Y%m%d_%H%M%S) --summary \
		--compare $(DATA)/opensim/opensim_run_inverse_dynamics.sto
	stamp=$$(date +%Y%m%d_%H%M%S) && $(PY) -m kinestream.launch.gait_pipeline \
		--c3d $(DATA)/custom/ChgtDirection04.c3d --model $(CUSTOM_RUN)/BiomechanicalModel.mat \
		--plates 1=LFoot,2=RFoot --rate 0 --muscles polynomial --p 3 \
		--record $(DEMO_DIR)/ChgtDirection04_custom_$$stamp \
		--report $(DEMO_DIR)/ChgtDirection04_custom_$$stamp.png \
		--custom-results $(CUSTOM_RUN)/ChgtDirection04
	stamp=$$(date +%Y%m%d_%H%M%S) && $(PY) -m kinestream.launch.gait_pipeline \
		--c3d $(DATA)/custom/ChgtDirection04.c3d --tables $(DATA)/custom --model custom \
		--height 1.78 --mass 80 --plates 1=LFoot,2=RFoot --rate 0 \
		--muscles music --density 3,3 --record $(DEMO_DIR)/ChgtDirection04_muscles_$$stamp \
		--report $(DEMO_DIR)/ChgtDirection04_muscles_$$stamp.png \
		--custom-results $(CUSTOM_RUN)/ChgtDirection04
	$(PY) -m kinestream.launch.ride --ride $(DATA)/winx/winx_ride.json --duration 30 --rate 0 \
		--record $(DEMO_DIR)/winx_$$(date +%Y%m%d_%H%M%S) --summary

# the dashboard's test drives Debian's chromium, headless
chromium:
	command -v chromium >/dev/null || { apt-get update -qq && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; }

# the network isolation test makes a network namespace and a veth pair with ip (iproute2)
iproute2:
	command -v ip >/dev/null || { apt-get update -qq && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -qq iproute2 >/dev/null; }

test: setup chromium iproute2
	$(PY) -m pytest -q tests

# OpenSim, for the benchmarks' reference column only, in a venv of its own (optional:
# the benchmarks say so and skip that column when it cannot be installed)
$(VENV)-opensim/.ok:
	$(PYTHON) -m venv $(VENV)-opensim
	$(VENV)-opensim/bin/pip install --quiet --disable-pip-version-check opensim==4.6 && touch $@ \
		|| echo 'opensim 4.6 could not be installed: benchmarks skip the OpenSim column'

# solvers the benchmarks compare ours with, in the main venv (bench only)
$(VENV)/.bench: $(VENV)/.deps bench/requirements.lock
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps -r bench/requirements.lock
	touch $@

bench: setup $(VENV)/.bench
	-$(MAKE) --no-print-directory $(VENV)-opensim/.ok
	$(PY) bench/replay_record.py
	$(PY) bench/inverse_dynamics.py
	$(PY) bench/inverse_kinematics.py
	$(PY) bench/static_optimization.py
	$(PY) bench/music.py
	$(PY) bench/ride.py
	$(PY) bench/custom.py
	$(PY) bench/latency.py

lint: setup
	$(VENV)/bin/ruff check core nodes launch_scripts tests bench tools msgs kinestream
	$(VENV)/bin/ruff format --check core nodes launch_scripts tests bench tools msgs kinestream
	# mypy on the package by its installed module names, from the folders themselves
	$(PY) tools/typecheck.py

clean:
	rm -rf build $(VENV) $(VENV)-opensim out
