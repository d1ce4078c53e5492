PY ?= python3.11
VENV := .venv
STAMP := $(VENV)/.installed

.PHONY: run test bench clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(VENV)/bin/python || $(PY) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip==26.3
	# [btt] (bladesight, for one cross-check test): +19 s, +500 MB (llvmlite 173, polars 176)
	$(VENV)/bin/pip install --quiet -c constraints.txt -e '.[ros,test,studies,btt,foxglove]'
	# bytecode now: an editable install has none, and with PYTHONDONTWRITEBYTECODE set every
	# command would compile the package again (50-60 ms of `detune-sim aero`, measured)
	$(VENV)/bin/python -m compileall -q detune_sim ros_node
	touch $(STAMP)

run: $(STAMP)
	$(VENV)/bin/detune-sim reproduce --sensitivity
	for c in 1 2 3 4 5; do \
	  $(VENV)/bin/detune-sim run --case $$c --k 1.0 --duration 400 --excitation pluck \
	    --out logs/case$$c --overwrite || exit 1; \
	done
	$(VENV)/bin/detune-sim logs logs

test: $(STAMP)
	$(VENV)/bin/python -m pytest -q --durations=25

bench: $(STAMP)
	$(VENV)/bin/python -m bench

clean:
	rm -rf $(VENV)
