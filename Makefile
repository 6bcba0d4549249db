# tmd_torque: the two README commands are `make demo` (set up + main job) and `make test`.
.PHONY: setup demo test lint bench clean dataset observations train

setup:
	bash scripts/setup.sh

# The main job: the node suite brought up with its config and the demo scenario run against it.
# (the torque network on a test-split object: the YCB bleach cleanser, unseen in training)
DEMO_GRASPS ?= grasps/ycb_021_bleach_cleanser.json
demo: setup
	scripts/tmd bringup --demo --predictor network --demo-args "--grasp-file $(DEMO_GRASPS)"

lint: setup
	scripts/tmd ruff check .

test: setup lint
	scripts/tmd python -m pytest

bench: setup
	scripts/tmd python bench/bench_impedance_latency.py

# The learned predictor's chain (README "The torque network"): labels on Ray (resumable: rerun
# to continue), the SDF observations regenerated from them, training (resumable), shipping.
# data/ds_v1 is the committed dataset (made by an earlier label configuration, see
# docs/DATASET.md); `make dataset` generates a new one with the current code into NEW_DATASET,
# then `make observations train DATASET=data/ds_v2` trains on it.
DATASET ?= data/ds_v1
NEW_DATASET ?= data/ds_v2
OBJECTS ?= 900
RUN ?= out/train_v1
dataset: setup
	OMP_NUM_THREADS=1 scripts/tmd tmd-torque data generate --out $(NEW_DATASET) --objects $(OBJECTS) --seed 0

observations: setup
	OMP_NUM_THREADS=1 scripts/tmd tmd-torque data observations $(DATASET)

train: setup
	scripts/tmd tmd-torque network train --data $(DATASET) --out $(RUN) --steps 2500 --eval-every 250 --threads 1
	scripts/tmd tmd-torque network ship $(RUN)
	scripts/tmd tmd-torque network calibrate --data $(DATASET)

clean:
	rm -rf build install log
