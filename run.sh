#!/usr/bin/env bash
# One entry point for a fresh machine. Every command first sets up what it needs:
#   bash run.sh reproduce   set up, then reproduce the paper's Table 1 and figures (results/)
#   bash run.sh test        set up, then run the whole suite (pytest, nbval, benchmark smoke)
#   bash run.sh lab [--instructor] [ARGS]
#                           set up, then serve the lab in JupyterLab on 127.0.0.1: the student
#                           lab (no solutions), or with --instructor everything (ARGS go to
#                           jupyter lab; --allow-root only as root, no browser without a display)
#   bash run.sh demo [ARGS] set up, then serve the explorer as a page of its own (Voila, the
#                           code hidden) on 127.0.0.1 for a classroom; ARGS go to voila
#   bash run.sh bench [--json] [--quick]
#                           set up, then time lmcore against its NumPy references (tools/bench.py)
#   bash run.sh book [--instructor]
#                           set up, then build the book (static HTML) into build/book/; the
#                           instructor's book, with the solutions, into build/book-instructor/
#   bash run.sh results [ARGS]
#                           set up, then fit the learned hazard on the development split
#                           (lmcore train-hazard -> data/models/hazard.json), then regenerate
#                           the bundled benchmark (data/results/): 10,000 development
#                           episodes (seed 1) and 10,000 held-out test episodes (seed 2028),
#                           then what an early warning buys (lmcore responses, 1,000 test
#                           worlds -> data/results/responses/), then notebooks 07, 08 and
#                           09 from them; ARGS go to lmcore benchmark
#   bash run.sh refresh     re-execute the committed notebooks and normalise them
#   bash run.sh setup       only set up
set -euo pipefail
cd "$(dirname "$0")"

PY=${PYTHON:-python3}
VENV=.venv
STAMP=$VENV/.lmcore-installed

setup() {
    # Debian packages: none are needed (wheels bring numba's LLVM and matplotlib's fonts);
    # python3-venv only where the interpreter lacks the venv module.
    if ! "$PY" -c "import venv, ensurepip" >/dev/null 2>&1; then
        echo "== installing python3-venv (apt)"
        apt-get update -qq && apt-get install -y -qq python3-venv
    fi
    if [ ! -x "$VENV/bin/python" ]; then
        echo "== creating $VENV with $("$PY" --version)"
        "$PY" -m venv "$VENV"
    fi
    # reinstall only when the pins or the project metadata changed
    want=$(cat environment.txt pyproject.toml | sha256sum | cut -d' ' -f1)
    if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$want" ]; then
        echo "== installing the pinned requirements (environment.txt)"
        "$VENV/bin/python" -m pip install -q --disable-pip-version-check -r environment.txt
        "$VENV/bin/python" -m pip install -q --disable-pip-version-check --no-deps -e . 2>&1 \
            | grep -v -i "warning" || true
        echo "$want" > "$STAMP"
    fi
    # git's clean filter for the notebooks (.gitattributes): a notebook run and saved in the
    # lab is, to git status, the committed file (scripts/refresh_notebooks.py)
    "$VENV/bin/python" scripts/refresh_notebooks.py --install-git-filter >/dev/null
}

# The browser suite's system packages: Debian's Chromium (Playwright drives it through
# executable_path; its own browser download is never used). Installed once, as root (CI).
setup_browser() {
    if [ ! -x /usr/bin/chromium ]; then
        echo "== installing chromium and chromium-driver (apt)"
        apt-get update -qq && apt-get install -y -qq chromium chromium-driver
    fi
}

run_tests() {
    local py=$VENV/bin/python
    # Chromium first: the book's test (tests/test_book.py) checks the pages in it too
    setup_browser
    echo "== unit, property and end-to-end tests"
    LMCORE_BROWSER_REQUIRED=1 "$py" -m pytest -n 2 -q --ignore=tests/browser tests
    echo "== notebooks under strict nbval (outputs compared)"
    "$py" -m pytest -n 2 --dist loadfile -q -p no:cacheprovider --nbval \
        --nbval-cell-timeout=600 --nbval-sanitize-with tests/nbval_sanitize.cfg \
        notebooks/*.ipynb notebooks/apps/*.ipynb notebooks/exercises/solutions/*.ipynb
    echo "== core tests with numba hidden (lmcore on its readable references)"
    PYTHONPATH=tests/no_numba "$py" -m pytest -n 2 -q -p no:cacheprovider \
        tests/test_forces.py tests/test_sensor.py tests/test_dbf.py tests/test_baselines.py \
        tests/test_simulator.py tests/test_scoring.py tests/test_paper_cases.py tests/test_world.py
    echo "== the book: built offline, warnings as errors, internal links checked"
    "$py" scripts/build_book.py
    echo "== the exercises through a real nbgrader (generate, autograde five students)"
    "$py" scripts/grade_exercises.py
    echo "== the lab in JupyterLab in headless Chromium (tests/browser)"
    local t0=$SECONDS
    LMCORE_BROWSER_REQUIRED=1 "$py" -m pytest -q -p no:cacheprovider --durations=8 tests/browser
    echo "   browser suite: $((SECONDS - t0)) s"
    echo "== benchmark, quick mode (proves it runs; figures are rough)"
    "$VENV/bin/python" -m tools.bench --quick
    echo "== random-world benchmark, quick: 40 development and 40 test episodes, then 20 + 20 on local processes and on a Dask LocalCluster"
    "$VENV/bin/lmcore" benchmark --episodes 40 --seed 7 --jobs 2 --out results/benchmark-quick \
        --overwrite --compare-dask 20
    echo "== what an early warning buys, quick: 12 test worlds, every predictor x response"
    "$VENV/bin/lmcore" responses --episodes 12 --jobs 2 --out results/responses-quick
    echo "== one replanning step on the office map (scripts/replan_cost.py)"
    "$VENV/bin/python" scripts/replan_cost.py
}

# The student lab's root, build/lab/, staged at each start (lab/README.md) by tools/lab.py,
# the same code that stages the browser suite's server (tests/browser): copies of the
# notebooks, notebooks/apps, notebooks/exercises/student, docs/*.md and data, so that the
# notebooks' links (../docs/method.md) and the files they name (data/scenarios/wall.json)
# resolve; never the solutions, the exercises' README or nbgrader_config.py. Copies, not
# links (the server's /files/ refuses links out of its root). A notebook a student changed
# stays as the student left it; one the student did not change (the same as its last staged
# copy, kept in build/lab-staged/) follows the repository. docs/ and data/ are renewed.
stage_lab() {
    "$VENV/bin/python" -m tools.lab build/lab --staged build/lab-staged
}

# The lab's servers find lmcore: the venv's bin first on PATH (and VIRTUAL_ENV), inherited
# by the kernels and the lab's terminals (bash with lab/terminal-rc.sh, not a login shell,
# whose /etc/profile would reset PATH), so `python -m lmcore ...` runs there.
use_venv() {
    export VIRTUAL_ENV="$PWD/$VENV"
    export PATH="$VIRTUAL_ENV/bin:$PATH"
}

# jupyter lab on 127.0.0.1: as root it needs --allow-root; with no display to open a
# browser on (a server, a container) it opens none and prints the URL with its token.
#   bash run.sh lab [ARGS]               the student lab: root build/lab/ (stage_lab), opening
#                                        on notebooks/, nbgrader's extensions off
#   bash run.sh lab --instructor [ARGS]  everything: the repository's root (solutions,
#                                        docs, data, ...), opening on notebooks/, nbgrader on
# Both: no news pop-up, no update check (lab/settings/overrides.json).
run_lab() {
    local here=$PWD root=$PWD/build/lab
    if [ "${1:-}" = --instructor ]; then
        shift
        root=$PWD
    else
        stage_lab
        export JUPYTER_CONFIG_PATH="$here/lab/student${JUPYTER_CONFIG_PATH:+:$JUPYTER_CONFIG_PATH}"
    fi
    use_venv
    # the terminals: bash with lab/terminal-rc.sh (the venv first on PATH after ~/.bashrc)
    local args=(--ServerApp.ip=127.0.0.1 "--ServerApp.root_dir=$root"
                --LabApp.default_url=/lab/tree/notebooks
                "--LabApp.app_settings_dir=$here/lab/settings"
                "--ServerApp.terminado_settings=shell_command=bash --rcfile $here/lab/terminal-rc.sh -i")
    if [ "$(id -u)" = 0 ]; then
        args+=(--allow-root)
    fi
    if [ -z "${DISPLAY:-}" ] && [ -z "${WAYLAND_DISPLAY:-}" ] && [ "$(uname)" != Darwin ]; then
        args+=(--no-browser)
    fi
    # started in its root: a terminal opens there (and a relative folder asked for by the
    # lab is looked up there first, not in the repository)
    cd "$root"
    exec "$here/$VENV/bin/jupyter" lab "${args[@]}" "$@"
}

# Voila's lab template without its FontAwesome stylesheets from a CDN (they fail offline;
# Voila's widget bundle brings the icons): the template "lmcore" in build/voila/.
stage_voila() {
    local lab="$VENV/share/jupyter/voila/templates/lab" dest=build/voila/voila/templates/lmcore
    mkdir -p "$dest"
    grep -v 'cdn.jsdelivr.net/npm/@fortawesome' "$lab/index.html.j2" > "$dest/index.html.j2"
    echo '{"base_template": "lab"}' > "$dest/conf.json"
}

# The explorer alone (notebooks/apps/explorer.ipynb) in Voila, for a classroom demo: on
# 127.0.0.1 with a token (printed with the URL); no browser opened without a display.
# nbgrader's lab extensions are not loaded (they fail in Voila) nor any CDN stylesheet.
run_demo() {
    stage_voila
    use_venv
    export JUPYTER_PATH="$PWD/build/voila${JUPYTER_PATH:+:$JUPYTER_PATH}"
    local args=(--Voila.ip=127.0.0.1 --token --template=lmcore
                "--VoilaConfiguration.extension_denylist=['@jupyter/nbgrader']")
    if [ -z "${DISPLAY:-}" ] && [ -z "${WAYLAND_DISPLAY:-}" ] && [ "$(uname)" != Darwin ]; then
        args+=(--no-browser)
    fi
    exec "$VENV/bin/voila" "${args[@]}" "$@" notebooks/apps/explorer.ipynb
}

cmd=${1:-}
case "$cmd" in
    setup) setup ;;
    reproduce) setup; shift; "$VENV/bin/lmcore" reproduce "$@" ;;
    test) setup; run_tests ;;
    lab) setup; shift; run_lab "$@" ;;
    demo) setup; shift; run_demo "$@" ;;
    bench) setup; shift; "$VENV/bin/python" -m tools.bench "$@" ;;
    book) setup; shift; "$VENV/bin/python" scripts/build_book.py "$@" ;;
    refresh) setup; shift; "$VENV/bin/python" scripts/refresh_notebooks.py "$@" ;;
    results) setup; shift
        "$VENV/bin/lmcore" train-hazard --episodes 10000 --dev-seed 1 --jobs 2
        "$VENV/bin/lmcore" benchmark --episodes 10000 --dev-episodes 10000 --seed 2028 \
            --dev-seed 1 --jobs 2 --out data/results --overwrite "$@"
        "$VENV/bin/lmcore" responses --episodes 1000 --jobs 2 --out data/results/responses
        "$VENV/bin/python" scripts/make_notebook07.py
        "$VENV/bin/python" scripts/make_notebook08.py
        "$VENV/bin/python" scripts/make_notebook09.py
        "$VENV/bin/python" scripts/refresh_notebooks.py notebooks/07-how-often-does-it-work.ipynb \
            notebooks/08-a-predictor-of-ours.ipynb notebooks/09-when-the-alarm-rings.ipynb ;;
    *) echo "usage: bash run.sh {reproduce|test|lab|demo|bench|book|refresh|results|setup}" >&2
        exit 2 ;;
esac
