#!/usr/bin/env bash
# Install Debian's headless-capable `chromium` for tests/test_browser.py when it is missing.
# Quiet and non-interactive; exits non-zero with a message when it cannot install it.
set -euo pipefail

CHROMIUM=/usr/bin/chromium
if [ -x "$CHROMIUM" ]; then
    exit 0
fi

fail() {
    echo "install_chromium.sh: $*" >&2
    echo "install_chromium.sh: tests/test_browser.py needs $CHROMIUM (Debian package 'chromium')." >&2
    exit 1
}

command -v apt-get >/dev/null 2>&1 || fail "apt-get not found: install 'chromium' by other means"

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    command -v sudo >/dev/null 2>&1 || fail "not root and sudo is not available"
    SUDO="sudo -n"
fi

export DEBIAN_FRONTEND=noninteractive
LOG="$(mktemp "${TMPDIR:-/tmp}/install_chromium.XXXXXX.log")"
if ! $SUDO apt-get update -qq >"$LOG" 2>&1; then
    cat "$LOG" >&2
    fail "apt-get update failed (log above)"
fi
if ! $SUDO apt-get install -y -qq --no-install-recommends chromium fonts-liberation >"$LOG" 2>&1
then
    cat "$LOG" >&2
    fail "apt-get install chromium failed (log above)"
fi
rm -f "$LOG"
[ -x "$CHROMIUM" ] || fail "the package installed but $CHROMIUM is still missing"
"$CHROMIUM" --version >/dev/null 2>&1 || fail "$CHROMIUM is installed but does not run"
echo "install_chromium.sh: $("$CHROMIUM" --version 2>/dev/null)"
