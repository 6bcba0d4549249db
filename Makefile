# tmd_torque: the two README commands are `make demo` (set up + main job) and `make test`.
.PHONY: setup demo test lint bench clean

setup:
	bash scripts/setup.sh

# The main job: the node suite brought up with its config and the demo scenario run against it.
demo: setup
	scripts/tmd bringup --demo

lint: setup
	scripts/tmd ruff check .

test: setup lint
	scripts/tmd python -m pytest

bench: setup
	scripts/tmd python bench/bench_impedance_latency.py

clean:
	rm -rf build install log
