# drpose developer commands. `make install && make test` is the whole set-up.
PY      ?= .venv/bin/python
TORCH   ?= torch==2.13.0
CKPT    ?=
PYTEST  := $(PY) -m pytest

.PHONY: install test test-slow test-all train eval bench table5 reproduce-cmu clean

install:
	python3 -m venv .venv
	$(PY) -m pip install -q --upgrade pip
	# CPU build of torch from this machine's disk; with a GPU, install your own torch into .venv first
	$(PY) -c "import torch" 2>/dev/null || $(PY) -m pip install -q "$(TORCH)"
	$(PY) -m pip install -q -e ".[test]"

# pytest exits 5 when it collected no test: for `test` that is a broken set-up (fail loudly); for
# `test-slow` it only means there is no slow test on this checkout.
test:
	@$(PYTEST) -q -m "not slow and not cuda" -p no:cacheprovider; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests (exit 5)"; exit 1; fi; exit $$rc

test-slow:
	@$(PYTEST) -q -m "slow" -p no:cacheprovider; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test-slow: no slow tests collected"; exit 0; fi; exit $$rc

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
	@d="$$(ls -td multirun/table5/*/* | head -1)"; $(PY) -m drpose.tables table5 "$$d" --plot "$$d/error_vs_hk.png"

# The CMU real-motion benchmark, both protocols (docs/results.md).
reproduce-cmu:
	bash scripts/reproduce_cmu.sh
