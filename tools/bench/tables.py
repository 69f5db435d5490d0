#!/usr/bin/env python3
"""The benchmark tables in docs/performance.md, rendered from the committed JSON, never typed.

  tools/bench/tables.py write [DOC]   rewrite the generated blocks of DOC (default docs/performance.md)
  tools/bench/tables.py check [DOC]   exit 1 if a block differs from what the JSON says (ctest runs this)

Blocks: <!-- bench-results:begin/end --> from bench-results.json (tools/bench/run-all), and
<!-- seal-compare:begin/end --> from bench-seal.json (tools/bench/seal-compare). Each JSON holds
its rows (figure, value, target, met) as the bench that measured them judged them."""
import json
import os
import sys

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))


def table(rows, met_words):
    out = ["| figure | value | target | met |", "|---|---|---|---|"]
    for r in rows:
        met = "-" if r["met"] is None else (met_words[0] if r["met"] else met_words[1])
        out.append(f'| {r["figure"]} | {r["value"]} | {r["target"]} | {met} |')
    return "\n".join(out)


def bench_results():
    d = json.load(open(os.path.join(ROOT, "bench-results.json")))
    m = d["machine"]
    intro = (f'`tools/bench/run-all`, {m["date"]}, {m["cpu"]} ({m["cores"]} cores, {m["memory_gib"]} GiB, '
             f'Linux {m["kernel"]}), binaries of {m["software"]}; the run took {m["elapsed_s"]} s. JSON: `bench-results.json`.')
    return intro + "\n\n" + table(d["summary"], ("yes", "**no**"))


def seal_compare():
    d = json.load(open(os.path.join(ROOT, "bench-seal.json")))
    intro = (f'`tools/bench/seal-compare`, {d["date"]}, {d["rounds"]} alternating rounds, sealed ({d["software"]}) '
             f'beside the loop before sealing ({d["base"]}); JSON: `bench-seal.json`.')
    return intro + "\n\n" + table(d["rows"], ("met", "**not met**"))


BLOCKS = {"bench-results": bench_results, "seal-compare": seal_compare}


def render(text):
    for name, make in BLOCKS.items():
        begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
        if begin not in text or end not in text:
            raise SystemExit(f"tables.py: no {begin} ... {end} block")
        head, rest = text.split(begin, 1)
        _, tail = rest.split(end, 1)
        text = head + begin + "\n" + make() + "\n" + end + tail
    return text


def main():
    if len(sys.argv) < 2 or sys.argv[1] not in ("write", "check"):
        raise SystemExit(__doc__)
    doc = sys.argv[2] if len(sys.argv) > 2 else os.path.join(ROOT, "docs", "performance.md")
    text = open(doc).read()
    new = render(text)
    if sys.argv[1] == "write":
        if new != text:
            open(doc, "w").write(new)
        print(f"tables: {doc} current")
        return
    if new != text:
        print(f"tables: {doc} differs from the JSON: run tools/bench/tables.py write")
        sys.exit(1)
    print(f"tables: {doc} matches bench-results.json and bench-seal.json")


main()
