#!/usr/bin/env bash
# Creates (once) the Python environment of the gateway's tests: a venv with the pinned
# packages of fixtures/requirements.txt (rosbags for the CDR fixtures, cyclonedds for the
# DDS interop tests, and every package they pull in). Fails if the venv then holds any
# package, or any version, the file does not pin. Idempotent: does nothing when the venv
# already has exactly these requirements. Prints the venv's python on stdout.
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
python3 -m venv --clear "$venv" >&2
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$req" >&2
# Everything pinned: what the venv holds is what the file says, nothing unpinned pulled in.
pinned="$(grep -v -e '^#' -e '^$' "$req" | LC_ALL=C sort -f)"
frozen="$("$venv/bin/python" -m pip freeze --disable-pip-version-check | LC_ALL=C sort -f)"
if [[ "$pinned" != "$frozen" ]]; then
    echo "$venv holds other packages than $req pins:" >&2
    diff <(echo "$pinned") <(echo "$frozen") >&2 || true
    exit 1
fi
cp "$req" "$stamp"
echo "$venv/bin/python"
