# Setup and the two entry points. `make demo` and `make test` create .venv/ when it is missing.
PY := .venv/bin/python
VENV_STAMP := .venv/.installed

.PHONY: demo look test lint bench dataset clean-venv

$(VENV_STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv .venv
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[test]'
	touch $(VENV_STAMP)

demo: $(VENV_STAMP)
	mkdir -p out
	.venv/bin/warpfrs cutin --device cpu --plot out/cutin.png --rerun out/cutin.rrd

# Screenshots of every kind of Rerun recording in the real viewer (headless; Linux without a GPU:
# apt-get install mesa-vulkan-drivers), to out/look/KIND.png.
look: $(VENV_STAMP)
	$(PY) -m scenarios.look

test: lint
	$(PY) -m pytest -q

lint: $(VENV_STAMP)
	.venv/bin/ruff check .

bench: $(VENV_STAMP)
	$(PY) -m benchmarks --device auto

# The training data of the predictor: 14 simulated 15-min recordings -> balanced samples (~14 min).
dataset: $(VENV_STAMP)
	.venv/bin/warpfrs data generate --out out/data/sim --recordings 14 --minutes 15 --seed 0 --jobs 2 --overwrite
	.venv/bin/warpfrs data extract out/data/sim -o out/data/train.npz --split train --balance --seed 0
	.venv/bin/warpfrs data extract out/data/sim -o out/data/val.npz --split val --balance --seed 0
	.venv/bin/warpfrs data extract out/data/sim -o out/data/test.npz --split test --balance --seed 0

clean-venv:
	rm -rf .venv
