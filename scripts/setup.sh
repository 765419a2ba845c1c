#!/usr/bin/env bash
# Idempotent setup: LIGGGHTS (Debian) and the Python package in a virtual environment.
# Usage: scripts/setup.sh PYTHON VENV [EXTRAS]
#   EXTRAS "" (make dem): LIGGGHTS and the suite's packages only; "test" (make test): also pytest, mpmath and, as
#   root, the one-node Slurm the submission test starts; "test,bench" (make bench): also the benchmark's peers.
set -euo pipefail
PYTHON=${1:-python3}
VENV=${2:-.venv}
EXTRAS=${3-}

if ! command -v liggghts >/dev/null 2>&1 || ! command -v mpirun >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ]; then
        echo "setup: installing LIGGGHTS from Debian (liggghts, with OpenMPI's mpirun)"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends liggghts >/dev/null
    else
        echo "setup: LIGGGHTS is not installed. Install it as root with:" >&2
        echo "    sudo sh -c 'apt-get update && apt-get install -y --no-install-recommends liggghts'" >&2
        exit 1
    fi
fi

"$PYTHON" - <<'PY' || { echo "setup: Python 3.11 or newer is needed (got $("$PYTHON" --version 2>&1)); set PYTHON=..." >&2; exit 1; }
import sys
sys.exit(0 if sys.version_info >= (3, 11) else 1)
PY

if [ ! -x "$VENV/bin/python" ]; then
    echo "setup: creating virtual environment $VENV"
    "$PYTHON" -m venv "$VENV"
fi
stamp="$VENV/.installed-${EXTRAS:-core}"
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
    echo "setup: installing the suite and its Python dependencies (${EXTRAS:-core}) into $VENV"
    # uv resolves and installs the same versions as pip in a fraction of the time (measured here: 16 s against
    # 2 min 13 s for the test extras into a new venv); pip does it where uv cannot be had.
    if "$VENV/bin/python" -m pip install -q --disable-pip-version-check uv 2>/dev/null; then
        "$VENV/bin/python" -m uv pip install -q --python "$VENV/bin/python" -e ".${EXTRAS:+[$EXTRAS]}"
    else
        "$VENV/bin/python" -m pip install -q --disable-pip-version-check -e ".${EXTRAS:+[$EXTRAS]}"
    fi
    touch "$stamp"
fi

# The Slurm test (tests/dem_inputs/test_submit.py) starts a one-node Slurm here: Debian's slurm-wlm and munge,
# and libpmix-dev (Slurm's PMIx plugin loads the unversioned libpmix.so to start Open MPI under srun).
if [[ ",$EXTRAS," == *",test,"* ]] && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1 && \
        { ! command -v slurmctld >/dev/null 2>&1 || ! command -v munged >/dev/null 2>&1 || \
          [ ! -e /usr/lib/x86_64-linux-gnu/libpmix.so ] && [ ! -e /usr/lib/aarch64-linux-gnu/libpmix.so ]; }; then
    echo "setup: installing slurm-wlm, munge and libpmix-dev: only for the test suite, whose Slurm submission test"
    echo "       (tests/dem_inputs/test_submit.py) starts a one-node Slurm on this machine; make dem does not need them"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends slurm-wlm munge libpmix-dev >/dev/null
fi

# The report's browser test (tests/compare/test_report_browser.py) opens report.html in Debian's headless Chromium
# through Playwright (which is told to use /usr/bin/chromium: it cannot download its own browser here).
if [[ ",$EXTRAS," == *",test,"* ]] && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1 && \
        ! command -v chromium >/dev/null 2>&1; then
    echo "setup: installing chromium: only for the test suite, whose browser test opens the HTML report"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium >/dev/null
fi
