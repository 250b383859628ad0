#!/usr/bin/env bash
# Creates (idempotently) the Python venv used by the neuromorphic parity tests:
# nengo 3.2.0, nengo-loihi 1.1.0, numpy 1.26.4, scipy < 1.14 (the Python package registry only).
# Venv location: ${SCPG_LOIHI_VENV:-<repo root>/.venv-loihi}. The last line printed is the
# absolute path of the venv's python.
set -euo pipefail

repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${SCPG_LOIHI_VENV:-${repo_root}/.venv-loihi}"
nengo_version="3.2.0"
loihi_version="1.1.0"

mkdir -p "$(dirname "${venv}")"
venv="$(cd "$(dirname "${venv}")" && pwd)/$(basename "${venv}")"
py="${venv}/bin/python"

have_loihi() {
    "${py}" - "${nengo_version}" "${loihi_version}" <<'PY' >/dev/null 2>&1
import sys
import nengo, nengo_loihi, numpy, scipy
ok = nengo.__version__ == sys.argv[1] and nengo_loihi.__version__ == sys.argv[2]
sys.exit(0 if ok else 1)
PY
}

if [ -x "${py}" ] && have_loihi; then
    echo "nengo-loihi ${loihi_version} already installed in ${venv}" >&2
else
    if [ ! -x "${py}" ]; then
        python3 -m venv "${venv}"
    fi
    "${py}" -m pip install -q --disable-pip-version-check \
        "nengo==${nengo_version}" "nengo-loihi==${loihi_version}" "numpy==1.26.4" "scipy<1.14" >&2
    if ! have_loihi; then
        echo "error: nengo ${nengo_version} / nengo-loihi ${loihi_version} not importable from ${py} after install" >&2
        exit 1
    fi
fi

echo "${py}"
