#!/usr/bin/env python3
"""The docs stay a house one can walk through:
  - every relative link in a tracked Markdown file resolves to a file or folder in the repository;
  - nothing points outside the repository (no "../shared", no path above the root);
  - every folder under services/ and tools/ that builds something has a README.md, and each
    binary it builds (add_executable / tether_tool) is named in it;
  - the top README links every such folder README.
Usage: tests/style/check_docs.py SOURCE_DIR"""
import os
import re
import subprocess
import sys

root = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else ".")
try:
    files = subprocess.run(["git", "-C", root, "ls-files", "--cached", "--others", "--exclude-standard", "*.md"], capture_output=True, text=True, check=True).stdout.split()
except (subprocess.CalledProcessError, FileNotFoundError):
    files = [os.path.relpath(os.path.join(d, f), root) for d, _, fs in os.walk(root) if "/build" not in d for f in fs if f.endswith(".md")]
problems = []
link = re.compile(r"\]\(([^)\s]+)\)")
for f in files:
    text = open(os.path.join(root, f), encoding="utf-8").read()
    if "../shared" in text:
        problems.append(f"{f}: points outside the repository (../shared)")
    for target in link.findall(text):
        if re.match(r"^(https?:|mailto:|#)", target):
            continue
        path = target.split("#", 1)[0]
        resolved = os.path.normpath(os.path.join(root, os.path.dirname(f), path))
        if not resolved.startswith(root + os.sep) and resolved != root:
            problems.append(f"{f}: link {target} leaves the repository")
        elif not os.path.exists(resolved):
            problems.append(f"{f}: broken link {target}")

top = open(os.path.join(root, "README.md"), encoding="utf-8").read()
binary = re.compile(r"add_executable\((tether-[a-z0-9-]+)|tether_tool\(([a-z0-9-]+)")
for group in ("services", "tools"):
    cmake = open(os.path.join(root, group, "CMakeLists.txt"), encoding="utf-8").read()
    for folder in sorted(os.listdir(os.path.join(root, group))):
        d = os.path.join(root, group, folder)
        if not os.path.isdir(d):
            continue
        readme = os.path.join(d, "README.md")
        if not os.path.exists(readme):
            problems.append(f"{group}/{folder}: no README.md")
            continue
        if f"{group}/{folder}/README.md" not in top:
            problems.append(f"README.md does not link {group}/{folder}/README.md")
        text = open(readme, encoding="utf-8").read()
        own = os.path.join(d, "CMakeLists.txt")
        sources = open(own, encoding="utf-8").read() if os.path.exists(own) else ""
        # tools/ declares its binaries in tools/CMakeLists.txt, by source folder
        if group == "tools":
            sources += "\n".join(l for l in cmake.splitlines() if f" {folder}/" in l or f"({folder}/" in l)
        for m in binary.finditer(sources):
            name = m.group(1) or "tether-" + m.group(2)
            if name not in text:
                problems.append(f"{group}/{folder}/README.md does not document {name}")
if problems:
    print("\n".join(problems))
    sys.exit(1)
print(f"docs: {len(files)} Markdown files, every link inside the repository, every binary documented where it lives")
