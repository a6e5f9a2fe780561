# drpose developer commands. `make install && make test` is the whole set-up.
PY      ?= .venv/bin/python
TORCH   ?= torch==2.13.0
CKPT    ?=
PYTEST  := $(PY) -m pytest

.PHONY: install install-detector install-blender lint test test-unit test-e2e test-slow fuzz test-all train eval bench table5 reproduce-cmu clean

install:
	python3 -m venv .venv
	$(PY) -m pip install -q --upgrade pip
	# CPU build of torch from this machine's disk; with a GPU, install your own torch into .venv first
	$(PY) -c "import torch" 2>/dev/null || $(PY) -m pip install -q "$(TORCH)"
	$(PY) -m pip install -q -e ".[test]"

# The 2D detector for predict.py on images and videos (README "Your own photo or video"): MediaPipe
# BlazePose in its own environment, because mediapipe 0.10.14 needs NumPy 1.x and protobuf < 5.
# predict.py looks for .venv-detector/; another DETECTOR_VENV needs detector.python=$(DETECTOR_VENV)/bin/python.
DETECTOR_VENV ?= .venv-detector
install-detector:
	test -x $(DETECTOR_VENV)/bin/python || python3 -m venv $(DETECTOR_VENV)
	$(DETECTOR_VENV)/bin/python -m pip install -q --upgrade pip
	$(DETECTOR_VENV)/bin/python -m pip install -q -r scripts/detector-requirements.txt
	$(DETECTOR_VENV)/bin/python -m pip install -q --no-deps mediapipe==0.10.14
	$(DETECTOR_VENV)/bin/python -c "import mediapipe as mp, cv2; mp.solutions.pose.Pose(model_complexity=1).close(); print('detector ready: mediapipe', mp.__version__, 'opencv', cv2.__version__)"

# Blender as a Python module for the BVH check (docs/animation.md; tests/e2e/test_bvh_blender.py, in `make test-slow`):
# bpy 5.0.1 from PyPI (a Python 3.11 wheel, about 370 MB) in its own environment. Its shared library links the
# X11/GL client libraries even without a display; on a bare Debian/Ubuntu install them first with
#   apt-get install libx11-6 libxext6 libxrender1 libxfixes3 libxi6 libxkbcommon0 libsm6 libice6 libgl1 libegl1
BLENDER_VENV ?= .venv-blender
install-blender:
	test -x $(BLENDER_VENV)/bin/python || python3.11 -m venv $(BLENDER_VENV)
	$(BLENDER_VENV)/bin/python -m pip install -q --upgrade pip
	$(BLENDER_VENV)/bin/python -m pip install -q bpy==5.0.1
	@missing="$$(ldd $(BLENDER_VENV)/lib/python3.11/site-packages/bpy/__init__.so | grep 'not found')"; \
	if [ -n "$$missing" ]; then echo "bpy needs system libraries (see the apt-get line in the Makefile):"; echo "$$missing"; exit 1; fi
	$(BLENDER_VENV)/bin/python -c "import bpy; print('blender ready: bpy', bpy.app.version_string)"

lint:
	$(PY) -m ruff check .

# The tests come in three tiers (tests/README.md): tests/unit/ (fast, nothing trained), tests/e2e/ (commands
# end to end; what trains shares one tiny trained run, copied per test), tests/fuzz/ (property tests of every
# reader on mutated files). `make test` runs all three without the slow ones. pytest exits 5 when it collected
# no test: for `test` that is a broken set-up (fail loudly); for `test-slow` it only means there is none.
# TEST_WORKERS pytest-xdist workers (2: the 2-core CI machine; many e2e tests spend most of their time in
# single-threaded subprocess start-ups); TEST_WORKERS=0 runs everything in one process.
TEST_WORKERS ?= 2
test:
	@$(PYTEST) -q -m "not slow and not cuda" -p no:cacheprovider -n $(TEST_WORKERS) --durations=15; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests (exit 5)"; exit 1; fi; exit $$rc

test-unit:
	$(PYTEST) -q -m "not slow and not cuda" -p no:cacheprovider tests/unit

test-e2e:
	$(PYTEST) -q -m "not slow and not cuda" -p no:cacheprovider tests/e2e

test-slow:
	@$(PYTEST) -q -m "slow" -p no:cacheprovider; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test-slow: no slow tests collected"; exit 0; fi; exit $$rc

# The property-based reader tests (tests/fuzz/) with 2,000 examples per reader (500 per kind of damaged
# photo or video, each decoded by OpenCV) from a printed seed
# (replay a failure with `make fuzz SEED=<seed>`); `make test` runs 25 fixed examples per reader.
SEED ?= $(shell date +%s)
fuzz:
	@echo "make fuzz: hypothesis seed $(SEED)"
	DRPOSE_FUZZ=full $(PYTEST) -q -p no:cacheprovider tests/fuzz/ --hypothesis-seed=$(SEED) --hypothesis-show-statistics

test-all:
	$(PYTEST) -q -p no:cacheprovider

train:
	$(PY) train.py

eval:
	$(PY) eval.py ckpt_path=$(CKPT)

bench:
	$(PY) -m drpose.bench

clean:
	rm -rf outputs multirun/*/ .pytest_cache

# Paper Table 5 grid on a trained refiner: make table5 CKPT=checkpoints/cmu/detector/refiner.ckpt
table5:
	@test -n "$(CKPT)" || (echo "usage: make table5 CKPT=<refiner.ckpt>"; exit 2)
	$(PY) eval.py -m experiment=table5 ckpt_path=$(CKPT) $(ARGS)
	@d="$$(ls -td multirun/table5/*/* | head -1)"; $(PY) -m drpose.reporting.sweep_tables table5 "$$d" --plot "$$d/error_vs_hk.png"

# The CMU real-motion benchmark, both protocols (docs/results.md).
reproduce-cmu:
	bash scripts/reproduce_cmu.sh
