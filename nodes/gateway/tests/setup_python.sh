#!/usr/bin/env bash
# Creates (once) the Python environment of the gateway's tests: a venv with the pinned
# packages of fixtures/requirements.txt (rosbags for the CDR fixtures, cyclonedds for the
# DDS interop tests). Idempotent: does nothing when the venv already has exactly these
# requirements. Prints the venv's python on stdout.
#
#   nodes/gateway/tests/setup_python.sh            # venv in <workspace>/target/pyenv
#   AIFNAV_PYENV=/some/dir nodes/gateway/tests/setup_python.sh
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../../.." && pwd)"
venv="${AIFNAV_PYENV:-$root/target/pyenv}"
req="$here/fixtures/requirements.txt"
stamp="$venv/.aifnav-requirements"
ready() { [[ -x "$venv/bin/python" && -f "$stamp" ]] && cmp -s "$req" "$stamp"; }
if ready; then
    echo "$venv/bin/python"
    exit 0
fi
# Tests run side by side and each may call this: one makes the venv, the others wait.
mkdir -p "$(dirname "$venv")"
exec 9>"$venv.lock"
flock 9
if ready; then
    echo "$venv/bin/python"
    exit 0
fi
python3 -m venv "$venv" >&2
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$req" >&2
cp "$req" "$stamp"
echo "$venv/bin/python"
