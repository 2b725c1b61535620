# Every target creates what it needs: the virtual environment, the packages and the FMUs.
PY := .venv/bin/python
STAMP := .venv/.installed

.PHONY: paper test test-slow fmus lint bench demo clean

paper: fmus ## the main job: the paper's four conditions -> results/, table and figures
	$(PY) -m biobot_cosim.cli run scenarios/paper/AS.toml scenarios/paper/VS.toml scenarios/paper/AG.toml scenarios/paper/VG.toml -o results/paper --jobs 2 --overwrite
	$(PY) -m biobot_cosim.cli report results/paper/AS results/paper/VS results/paper/AG results/paper/VG -o results/paper/report

demo: fmus ## one ventricular joint for 3 s: peak tension and a plot
	$(PY) -m biobot_cosim.cli demo -o results/demo

test: fmus ## the default (quick) test suite
	$(PY) -m pytest -q

test-slow: fmus ## the long studies too
	$(PY) -m pytest -q -m slow

bench: fmus
	$(PY) benchmarks/run_all.py

lint: $(STAMP)
	.venv/bin/ruff check biobot_cosim tests benchmarks

fmus: $(STAMP)
	$(PY) -m biobot_cosim.cli fmu build

$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv .venv
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

clean:
	rm -rf build results
