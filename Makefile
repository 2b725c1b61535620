# Every target creates what it needs: the virtual environment, the packages and the FMUs.
PY := .venv/bin/python
STAMP := .venv/.installed
LOCK := .ci/requirements.lock
UV := .venv/bin/uv
UV_VERSION := 0.13.15

.PHONY: paper navigate test test-slow fmus lint format docs bench demo clean lock

PAPER_RUNS := results/paper/AS results/paper/VS results/paper/AG results/paper/VG

paper: fmus ## the main job: the paper's four conditions -> results/ only (table, figures, films)
	$(PY) -m biobot_cosim run scenarios/paper/AS.toml scenarios/paper/VS.toml scenarios/paper/AG.toml scenarios/paper/VG.toml -o results/paper --jobs 2 --overwrite
	$(PY) -m biobot_cosim report $(PAPER_RUNS) -o results/paper/report --films

navigate: fmus ## the navigation cases and the navigation benchmark (paper's controller, designed robot) -> results/navigate/ only
	$(PY) -m biobot_cosim run $(foreach c,A_0 A_45 A_90 V_0 V_45 V_90,scenarios/navigate/$(c).toml) -o results/navigate --jobs 2 --overwrite
	$(PY) -m biobot_cosim report results/navigate/nav_* -o results/navigate/report
	$(PY) -m biobot_cosim study studies/navigate_paper.toml -o results/navigate/benchmark_paper --report
	$(PY) -m biobot_cosim study studies/navigate_designed.toml -o results/navigate/benchmark_designed --report

demo: fmus ## one ventricular joint for 3 s: peak tension and a plot
	$(PY) -m biobot_cosim demo -o results/demo

test: fmus lint ## lint, the layer check and the default (quick) test suite, on every core (pytest-xdist)
	@# Python's own bytecode cache on, whatever the caller's PYTHONDONTWRITEBYTECODE (some containers set it):
	@# the hundreds of processes the tests start would each compile the package from source (12 s of 76)
	PYTHONDONTWRITEBYTECODE= $(PY) -m pytest -q -n auto --dist loadfile --durations=10

test-slow: fmus ## the long studies and checks (marked slow), on every core
	PYTHONDONTWRITEBYTECODE= $(PY) -m pytest -q -n auto --dist loadfile -m slow --durations=10

lint: $(STAMP) ## ruff (lint and format) and the layer contracts of pyproject.toml
	.venv/bin/ruff check .
	.venv/bin/ruff format --check .
	.venv/bin/lint-imports

format: $(STAMP)
	.venv/bin/ruff check --fix .
	.venv/bin/ruff format .

docs: $(STAMP) ## refresh the docs: the key reference, the API reference (docs/api/, HTML, not committed); the tables and figure from results/ (after make paper / navigate)
	$(PY) -m biobot_cosim scenario-reference -o docs/scenario-reference.md
	$(PY) -m biobot_cosim.api.reference docs/api
	@if [ -f results/paper/VG/metrics.json ]; then \
		$(PY) -m biobot_cosim report $(PAPER_RUNS) -o results/paper/report --docs docs/results.md; \
	else echo "docs: no results/paper (run make paper first): docs/results.md left as it is"; fi
	@if ls results/navigate/nav_*/metrics.json >/dev/null 2>&1; then \
		$(PY) -m biobot_cosim report results/navigate/nav_* -o results/navigate/report --docs docs/navigation.md --docs-table navigation \
		&& mkdir -p docs/figures && cp results/navigate/report/navigation.png docs/figures/navigation.png; \
	else echo "docs: no results/navigate (run make navigate first): docs/navigation.md left as it is"; fi
	@if [ -f results/navigate/benchmark_designed/report/navigation.csv ] && [ -f results/navigate/benchmark_paper/report/navigation.csv ]; then \
		$(PY) -m biobot_cosim.studies.navigation_docs docs/navigation.md results/navigate/benchmark_paper results/navigate/benchmark_designed; \
	else echo "docs: no navigation benchmark (run make navigate first): its table and fans in docs/navigation.md left as they are"; fi
	@if [ -f results/interop-system/system_VS.png ]; then cp results/interop-system/system_VS.png docs/figures/interop_system_VS.png; \
	else echo "docs: no results/interop-system (run biobot-cosim interop --system scenarios/paper/VS.toml --duration 10 --master all -o results/interop-system, OMSimulator on PYTHONPATH; docs/interop.md): its figure left as it is"; fi

bench: fmus
	$(PY) benchmarks/run_all.py

IMPORTED := build/imported/fmi2/Land2017.fmu build/imported/fmi2/beeler_reuter_1977_Land2017.fmu

fmus: $(STAMP) $(IMPORTED) ## the FMUs (cells, mechanics, the imported CellML models of scenarios/cells) and the importer's native helper; the compiled kernels into the user's cache
	$(PY) -m biobot_cosim fmu build
	$(PY) -m biobot_cosim compile

build/imported/fmi2/Land2017.fmu: biobot_cosim/cells/models/Land2017.cellml $(wildcard biobot_cosim/cells/importer/*.py) biobot_cosim/cells/importer/model.c.template biobot_cosim/fmi/build.py $(STAMP)
	$(PY) -m biobot_cosim fmu import biobot_cosim/cells/models/Land2017.cellml

build/imported/fmi2/beeler_reuter_1977_Land2017.fmu: scenarios/cells/models/beeler_reuter_1977.cellml $(wildcard biobot_cosim/cells/importer/*.py) biobot_cosim/cells/importer/model.c.template biobot_cosim/fmi/build.py $(STAMP)
	$(PY) -m biobot_cosim fmu import scenarios/cells/models/beeler_reuter_1977.cellml --contraction builtin:Land2017 --period 1.5 --prepace-beats 10

# The packages: the versions locked in $(LOCK) (what the docs' figures were measured with), installed by
# uv (pinned here), about 30 s from an empty cache where pip took about 100 s; `make lock` regenerates it.
$(STAMP): pyproject.toml $(LOCK)
	test -x $(PY) || python3 -m venv .venv
	$(PY) -m pip install -q "uv==$(UV_VERSION)"
	$(UV) pip install --python $(PY) -q -r $(LOCK) -e .
	touch $(STAMP)

lock: ## regenerate the lock of the packages make installs: the newest versions pyproject.toml's ranges allow
	test -x $(UV) || (python3 -m venv .venv && $(PY) -m pip install -q "uv==$(UV_VERSION)")
	$(UV) pip compile pyproject.toml --extra dev --upgrade --python-version 3.11 \
		--python-platform x86_64-unknown-linux-gnu --no-header -q -o $(LOCK).new
	@{ echo "# The locked versions of what \`make\` installs (pyproject.toml with the dev extras), for CPython 3.11 on"; \
	   echo "# Linux x86-64. Regenerate with \`make lock\` (uv pip compile --upgrade); never edit by hand."; \
	   cat $(LOCK).new; } > $(LOCK) && rm $(LOCK).new
	@echo "wrote $(LOCK): run make test (the venv installs it) and commit it with the figures it gives"

clean:
	rm -rf build results
