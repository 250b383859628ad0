#!/usr/bin/env bash
# The project's test command: sets up the Python venv with Nengo 4.1 for the parity tests
# (idempotent, the Python package registry only), then runs the whole workspace's tests in release
# mode.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
SCPG_NENGO_PYTHON="$(bash scripts/nengo-venv.sh | tail -n 1)"
export SCPG_NENGO_PYTHON
export SCPG_LOIHI_PYTHON="$(bash scripts/loihi-venv.sh | tail -n 1)"
cargo test --release --workspace "$@"
