#!/usr/bin/env python3
"""The config tables in the docs, generated from the one declaration of each parameter.

Every parameter is declared once, where its program reads it (`cfg.get_double({"servo.rate_hz",
"Hz", "command rate"}, c.rate_hz, 10, 5000)`: key, unit, meaning, default, range). `BINARY
--print-config` prints what that binary reads as a Markdown table; this script puts that table
between the markers of a doc and checks that the committed tables are current.

  tools/docs/config_tables.py write BUILD_DIR    rewrite every block
  tools/docs/config_tables.py check BUILD_DIR    exit 1 if a block is not what its binary prints

A block:  <!-- config: tether-servo -->  ...table...  <!-- config: end -->
(extra words after the binary are passed to it, e.g. `tether-servo --robot arm6`)."""
import os
import re
import subprocess
import sys

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
BLOCK = re.compile(r"(<!-- config: (tether-[a-z0-9-]+)((?: [^>]*?)?) -->\n)(.*?)(<!-- config: end -->)", re.S)


def docs():
    for base, dirs, files in os.walk(ROOT):
        dirs[:] = [d for d in dirs if d not in (".git", "build") and not d.startswith("build")]
        for f in files:
            if f.endswith(".md"):
                yield os.path.join(base, f)


def printed(build, binary, args):
    cmd = [os.path.join(build, "bin", binary), *args.split(), "--print-config"]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    if r.returncode != 0:
        raise SystemExit(f"config_tables: {' '.join(cmd)} exited {r.returncode}: {r.stderr.strip()}")
    return r.stdout


def main():
    if len(sys.argv) != 3 or sys.argv[1] not in ("write", "check"):
        raise SystemExit(__doc__)
    mode, build = sys.argv[1], os.path.abspath(sys.argv[2])
    stale, blocks = [], 0
    for path in sorted(docs()):
        text = open(path, encoding="utf-8").read()
        if "<!-- config: " not in text:
            continue

        def fill(m):
            return m.group(1) + printed(build, m.group(2), m.group(3).strip()) + m.group(5)

        new = BLOCK.sub(fill, text)
        blocks += len(BLOCK.findall(text))
        if new != text:
            stale.append(os.path.relpath(path, ROOT))
            if mode == "write":
                open(path, "w", encoding="utf-8").write(new)
    if mode == "check" and stale:
        print("config tables not current (run tools/docs/config_tables.py write build): " + ", ".join(stale))
        sys.exit(1)
    print(f"config tables: {blocks} blocks {'written' if mode == 'write' else 'current'}")


main()
