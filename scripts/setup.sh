#!/usr/bin/env bash
# Sets up everything litebot needs, idempotently: the Debian packages of the EGL renderer and of the
# browser test (where apt-get is there and we may use it), then the virtual environment from environment.txt.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
PYTHON=${PYTHON:-python3}
DEBS="libegl1 libegl-mesa0 libgl1-mesa-dri chromium"

missing=""
for deb in $DEBS; do
  dpkg -s "$deb" >/dev/null 2>&1 || missing="$missing $deb"
done
if [ -n "$missing" ]; then
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    echo "setup: installing Debian packages:$missing"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $missing >/dev/null
  else
    echo "setup: cannot install$missing (needs apt-get as root)."
    echo "setup: without them litebot falls back to PyBullet's TinyRenderer and the browser test is skipped."
  fi
fi

stamp="$VENV/.litebot-installed"
want=$(cat environment.txt pyproject.toml | sha256sum | cut -c1-16)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi
[ -x "$VENV/bin/python" ] || "$PYTHON" -m venv "$VENV"
"$VENV/bin/python" -m pip install -q --disable-pip-version-check -r environment.txt
echo "$want" > "$stamp"
echo "setup: environment ready in $VENV"
