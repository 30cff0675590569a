#!/usr/bin/env bash
# System packages the tests need beyond pip: Debian's Chromium for the dashboard's
# browser test (Playwright drives /usr/bin/chromium; it never downloads a browser).
set -euo pipefail
if ! command -v chromium >/dev/null 2>&1; then
    if [ "$(id -u)" != 0 ]; then
        echo "chromium is missing: run 'sudo apt-get update && sudo apt-get install -y chromium'" >&2
        exit 1
    fi
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
fi
