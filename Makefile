# tmd_torque: the two README commands are `make demo` (set up + main job) and `make test`.
.PHONY: setup demo test test-fast colcon-test lint bench clean dataset observations train calibrate ground-truth-families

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

# The tests that start no DDS (not marked `ros`; test/conftest.py marks every test that uses the
# `ros` fixture or imports rclpy or the DDS helpers) and are not `slow`. TMD_TEST_NO_DDS=1 makes
# rclpy.init refuse in the test process and every Python process it starts, so a DDS test
# left unmarked fails here instead of passing slowly.
test-fast: setup
	TMD_TEST_NO_DDS=1 scripts/tmd python -m pytest -m "not ros and not slow"

# `colcon test` + `colcon test-result --verbose` (what a build farm or industrial_ci runs): colcon
# runs pytest in ros_package/, whose pytest.ini declares the subset: the same tests as test-fast
# (`make test` runs all). Fails on any failing test (test-result's exit status).
colcon-test: setup
	status=0; TMD_TEST_NO_DDS=1 scripts/tmd colcon test --packages-select tmd_torque \
	  --event-handlers console_direct+ --return-code-on-test-failure || status=$$?; \
	scripts/tmd colcon test-result --verbose --test-result-base build/tmd_torque || status=$$?; \
	exit $$status

bench: setup
	scripts/tmd python bench/bench_impedance_latency.py

# The learned predictor's chain (docs/NETWORK.md): labels on Ray (resumable: rerun
# to continue), the SDF observations regenerated from them, training (resumable), shipping.
# data/ds_v3 is the label set of the current code (0.25 mm contacts; docs/DATASET.md), ds_v1 and
# ds_v2 the earlier ones (1 mm contacts: kept for comparison, not mixed with ds_v3):
# `make dataset` continues ds_v3 (resumable), `make observations` rebuilds its SDFs,
# `make train` trains on ds_v3 (as the shipped weights were: RUN), ships and calibrates.
DATASETS ?= data/ds_v3
NEW_DATASET ?= data/ds_v3
OBJECTS ?= 1500
RUN ?= out/train_v11
dataset: setup
	OMP_NUM_THREADS=1 scripts/tmd tmd-torque data generate --out $(NEW_DATASET) --objects $(OBJECTS) --seed 0

observations: setup
	for d in $(DATASETS); do OMP_NUM_THREADS=1 scripts/tmd tmd-torque data observations $$d || exit 1; done

STEPS ?= 4000
NET ?= cpu-contact
train: setup
	OMP_NUM_THREADS=2 scripts/tmd tmd-torque network train --net $(NET) --data $(DATASETS) --out $(RUN) --steps $(STEPS) --eval-every 250 --threads 2
	scripts/tmd tmd-torque network ship $(RUN)
	$(MAKE) calibrate

# The shipped weights' output scale, chosen by simulated outcome on the VALIDATION split's grasps
# (docs/EVALUATION.md): the optimizer and the network at each scale through the paper's protocol,
# then the scale with the largest tight-hold share (held, F' <= F_g + max(1 N, 0.25 F_g)) among
# those holding within 5 points of the optimizer (tmd_torque.network.cli.choose_scale).
# Resumable (the results file).
VAL_GRASPS ?= 160
SCALES ?= 1.00 1.05 1.10 1.20 1.30
VAL_EVAL ?= out/eval_val_$(notdir $(RUN))
calibrate: setup
	OMP_NUM_THREADS=1 scripts/tmd tmd-torque sim evaluate --grasp-set val --dataset $(DATASETS) --workers 2 --n-grasps $(VAL_GRASPS) \
	  --sources optimizer $(foreach s,$(SCALES),network_x$(s)) --out $(VAL_EVAL) --no-progress
	scripts/tmd tmd-torque network calibrate --from-eval $(VAL_EVAL)

# The per-family ground truth on the test split and the family-held-out split
# (docs/GROUND_TRUTH.md, "Per-family ground truth"): the optimizer through the paper's protocol
# on GT_TEST_GRASPS / GT_FAMILY_GRASPS usable grasps of the test set (GT_PROC procedural
# test-range objects + the YCB test objects, GT_YCB: only the first GT_YCB) and of the family_test set (GT_PER_FAMILY objects
# per held-out family), then the by-family tables (by_family.md / .json in each folder).
# Resumable (the grasp sets' partial files, the results files).
GT_PROC ?= 40
GT_YCB ?=
GT_PER_FAMILY ?= 40
GT_TEST_GRASPS ?= 500
GT_FAMILY_GRASPS ?= 500
GT_WORKERS ?= 2
GT_TEST_SET ?= out/grasp_set_test_p$(GT_PROC)$(if $(GT_YCB),_y$(GT_YCB)).json
GT_FAMILY_SET ?= out/grasp_set_family_test_f$(GT_PER_FAMILY).json
GT_TEST_EVAL ?= out/gt_test_p$(GT_PROC)$(if $(GT_YCB),_y$(GT_YCB))
GT_FAMILY_EVAL ?= out/gt_family_test_f$(GT_PER_FAMILY)
ground-truth-families: setup
	OMP_NUM_THREADS=1 scripts/tmd tmd-torque sim evaluate --grasp-set test --n-procedural $(GT_PROC) \
	  $(if $(GT_YCB),--n-ycb $(GT_YCB)) --grasp-file $(GT_TEST_SET) --sources optimizer --n-grasps $(GT_TEST_GRASPS) \
	  --workers $(GT_WORKERS) --out $(GT_TEST_EVAL) --no-progress > /dev/null
	OMP_NUM_THREADS=1 scripts/tmd tmd-torque sim evaluate --grasp-set family_test --n-per-family $(GT_PER_FAMILY) \
	  --grasp-file $(GT_FAMILY_SET) --sources optimizer --n-grasps $(GT_FAMILY_GRASPS) \
	  --workers $(GT_WORKERS) --out $(GT_FAMILY_EVAL) --no-progress > /dev/null
	scripts/tmd tmd-torque sim report $(GT_TEST_EVAL) by-family --grasps $(GT_TEST_SET) \
	  --json $(GT_TEST_EVAL)/by_family.json > $(GT_TEST_EVAL)/by_family.md
	scripts/tmd tmd-torque sim report $(GT_FAMILY_EVAL) by-family --grasps $(GT_FAMILY_SET) \
	  --json $(GT_FAMILY_EVAL)/by_family.json > $(GT_FAMILY_EVAL)/by_family.md
	cat $(GT_TEST_EVAL)/by_family.md $(GT_FAMILY_EVAL)/by_family.md

clean:
	rm -rf build install log
