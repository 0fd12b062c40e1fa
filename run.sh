#!/usr/bin/env bash
# One entry point for a fresh machine. Every command first sets up what it needs:
#   bash run.sh reproduce   set up, then reproduce the paper's Table 1 and figures (results/)
#   bash run.sh test        set up, then run the whole suite (pytest, nbval, benchmark smoke)
#   bash run.sh lab         set up, then open the lab in JupyterLab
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
}

run_tests() {
    local py=$VENV/bin/python
    echo "== unit, property and end-to-end tests"
    "$py" -m pytest -n 2 -q tests
    echo "== notebooks under strict nbval (outputs compared)"
    "$py" -m pytest -n 2 --dist loadfile -q -p no:cacheprovider --nbval \
        --nbval-cell-timeout=600 --nbval-sanitize-with tests/nbval_sanitize.cfg \
        notebooks/*.ipynb notebooks/exercises/solutions/*.ipynb
    echo "== benchmark, quick mode (proves it runs; figures are rough)"
    "$VENV/bin/lmcore" bench --quick
    echo "== random-world benchmark, quick: 40 episodes, then the same on a Dask LocalCluster"
    "$VENV/bin/lmcore" benchmark --episodes 40 --seed 7 --jobs 2 --out results/benchmark-quick \
        --compare-dask 40
}

cmd=${1:-}
case "$cmd" in
    setup) setup ;;
    reproduce) setup; shift; "$VENV/bin/lmcore" reproduce "$@" ;;
    test) setup; run_tests ;;
    lab) setup; exec "$VENV/bin/jupyter" lab notebooks/ ;;
    *) echo "usage: bash run.sh {reproduce|test|lab|setup}" >&2; exit 2 ;;
esac
