#!/bin/sh
# Called by `make test`: tests/test_replay_browser.py needs Debian's headless
# Chromium. When `chromium` is on PATH this does nothing. When it is missing
# and we may install it (root, or password-less sudo, with apt-get) it runs
#     apt-get update -qq && apt-get install -y -qq chromium
# Otherwise it says how to install it and carries on: the browser test is
# then skipped (under CI=true it fails instead, and a failed install here
# fails `make test` at once).
set -u

if command -v chromium >/dev/null 2>&1 ||
        command -v chromium-browser >/dev/null 2>&1; then
    exit 0
fi

HOW="sudo apt-get update && sudo apt-get install -y chromium"
case "$(printf %s "${CI:-}" | tr '[:upper:]' '[:lower:]')" in
    true|1|yes) ON_CI=1 ;;
    *) ON_CI=0 ;;
esac

cannot() {
    if [ "$ON_CI" = 0 ]; then
        echo "ensure_chromium: $*; the browser test will be skipped." \
             "Install Chromium with: $HOW" >&2
        exit 0
    fi
    echo "ensure_chromium: $*, and under CI=true the browser test must" \
         "run. Install Chromium with: $HOW" >&2
    exit 1
}

command -v apt-get >/dev/null 2>&1 ||
    cannot "chromium is not installed and there is no apt-get"
if [ "$(id -u)" = 0 ]; then
    SUDO=
elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
    SUDO="sudo -n"
else
    cannot "chromium is not installed, and installing it needs root or" \
           "password-less sudo"
fi

echo "ensure_chromium: installing Debian's chromium for the browser test" \
     "(apt-get)" >&2
if $SUDO env DEBIAN_FRONTEND=noninteractive apt-get update -qq &&
        $SUDO env DEBIAN_FRONTEND=noninteractive \
            apt-get install -y -qq chromium >/dev/null; then
    exit 0
fi
cannot "installing chromium with apt-get failed"
