#!/usr/bin/env bash
# Creates (idempotently) the Python venv of the `scpg` package's tests and installs the package
# from python/ into it (rebuilt every time, so it is the checkout's code): nengo 4.1.0 and what
# Nengo's own test suite needs (pytest < 8, pytest-plt, pytest-rng, pytest-allclose,
# matplotlib), maturin, numpy, scipy (the Python package registry only).
# Venv location: ${SCPG_PY_VENV:-<repo root>/.venv-py}. The last line printed is the absolute
# path of the venv's python.
set -euo pipefail

repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${SCPG_PY_VENV:-${repo_root}/.venv-py}"
nengo_version="4.1.0"

mkdir -p "$(dirname "${venv}")"
venv="$(cd "$(dirname "${venv}")" && pwd)/$(basename "${venv}")"
py="${venv}/bin/python"

have_deps() {
    "${py}" - "${nengo_version}" <<'PY' >/dev/null 2>&1
import sys
import nengo, numpy, scipy, pytest, pytest_plt, pytest_rng, pytest_allclose, matplotlib, maturin
ok = nengo.__version__ == sys.argv[1] and int(pytest.__version__.split(".")[0]) < 8
sys.exit(0 if ok else 1)
PY
}

if [ -x "${py}" ] && have_deps; then
    echo "test dependencies already installed in ${venv}" >&2
else
    if [ ! -x "${py}" ]; then
        python3 -m venv "${venv}"
    fi
    "${py}" -m pip install -q --disable-pip-version-check "nengo==${nengo_version}" numpy scipy \
        "pytest>=7,<8" pytest-plt pytest-rng pytest-allclose matplotlib "maturin>=1.7,<2" >&2
    if ! have_deps; then
        echo "error: the test dependencies are not importable from ${py} after install" >&2
        exit 1
    fi
fi

# The package itself, from this checkout (maturin is the build backend; the build deps are in
# the venv already, so no isolated build environment is downloaded each time).
# (maturin's build hook runs the `maturin` program, so the venv's bin goes first on PATH)
PATH="${venv}/bin:${PATH}" "${py}" -m pip install -q --disable-pip-version-check \
    --no-build-isolation --force-reinstall --no-deps "${repo_root}/python" >&2
echo "${py}"
