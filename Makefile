# The README's two commands: `make demo` and `make test`. Each sets up .venv when missing.
# `make check` is the quick loop: lint and the tests not marked slow.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
TF2_MSGS := $(VENV)/.tf2_msgs
TF2_MSGS_SRC := $(wildcard interfaces/tf2_msgs/*.* interfaces/tf2_msgs/msg/*)

.PHONY: demo test check lint bench clean test-under-load stress-stops

$(STAMP): requirements.txt requirements-dev.txt setup.py walker_ros/executables.py $(TF2_MSGS_SRC)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r requirements-dev.txt
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	$(MAKE) --no-print-directory $(TF2_MSGS)
	touch $(STAMP)

# tf2_msgs is not on PyPI: build the real interface package (interfaces/tf2_msgs, TFMessage only)
# with the rosidl and ament_cmake wheels into the venv prefix, once. A ROS install has its own.
$(TF2_MSGS): $(TF2_MSGS_SRC) requirements.txt requirements-dev.txt
	rm -rf $(VENV)/tf2_msgs-build
	PATH="$(abspath $(BIN)):$$PATH" cmake -S interfaces/tf2_msgs -B $(VENV)/tf2_msgs-build \
		-DCMAKE_PREFIX_PATH="$(abspath $(VENV))" -DCMAKE_INSTALL_PREFIX="$(abspath $(VENV))" \
		-DPython3_EXECUTABLE="$(abspath $(BIN))/python" -DBUILD_TESTING=OFF > /dev/null
	cmake --build $(VENV)/tf2_msgs-build -j 2 > /dev/null
	cmake --install $(VENV)/tf2_msgs-build > /dev/null
	touch $@

demo: $(STAMP)
	$(BIN)/walker-ros demo

# Both on every core (pytest-xdist); each test leases a ROS domain no other process holds
# (walker_ros.testing).
test: $(STAMP) lint
	$(BIN)/python -m pytest -n auto --durations=15

check: $(STAMP) lint
	$(BIN)/python -m pytest -q -n auto -m "not slow"

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# The suite N times in a row beside two busy processes (TESTS: which tests; default all).
N ?= 5
TESTS ?=
test-under-load: $(STAMP)
	$(BIN)/python -c 'while True: pass' & one=$$!; \
	$(BIN)/python -c 'while True: pass' & two=$$!; \
	trap 'kill $$one $$two' EXIT; \
	for run in $$(seq $(N)); do \
		echo "test-under-load: run $$run of $(N)"; \
		$(BIN)/python -m pytest -q $(TESTS) || exit 1; \
	done

# Every executable started and stopped 100 times, the signal at a random moment (a few minutes
# each), and 50 runs of each kind of double stop and of recorded runs in a row; prints each
# one's exit times. `make test` runs 5 stops each and 3 of the others.
stress-stops: $(STAMP)
	WALKER_ROS_STOPS=100 $(BIN)/python -m pytest -q -s tests/test_signals.py -k stops_within
	WALKER_ROS_REPEATS=50 $(BIN)/python -m pytest -q tests/test_stops_keep_data.py \
		tests/test_complete_runs.py

# Every bench in bench/, one after the other (about 35 minutes on 2 cores): the table of
# figures, the CPU named, in runs/bench_report/table.md.
bench: $(STAMP)
	$(BIN)/python bench/report.py

clean:
	rm -rf $(VENV) build install log *.egg-info
