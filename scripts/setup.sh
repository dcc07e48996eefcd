#!/usr/bin/env bash
# Set up a fresh machine: .venv/ at the repo root with ROS 2 Jazzy (ros-jazzy-* wheels),
# the science stack and this package (editable). Idempotent. `--test` adds test tools,
# `--neon` the Neon bridge's client library.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
REQ=requirements.txt
case "${1:-}" in
  --test) REQ=requirements-test.txt ;;   # test tools, and everything below
  --neon) REQ=requirements-neon.txt ;;   # the Neon / Invisible bridge's client library
esac
if [[ ! -x .venv/bin/python ]]; then
  "$PYTHON" -m venv .venv
fi
# The pins of $REQ, their dependencies held by the lock (constraints.txt).
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r "$REQ" -c constraints.txt
.venv/bin/python -m pip install --quiet --disable-pip-version-check --no-deps -e .
echo "setup: .venv ready ($(.venv/bin/python --version), requirements from $REQ)"
