#!/usr/bin/env python3
"""The measured tables in the docs, rendered from the committed JSON, never typed.

  tools/bench/tables.py write [DOC]   rewrite the generated blocks of DOC (default: every doc below)
  tools/bench/tables.py check [DOC]   exit 1 if a block differs from what the JSON says (ctest runs this)

Blocks: <!-- bench-results:begin/end --> from bench-results.json (tools/bench/run-all) and
<!-- seal-compare:begin/end --> from bench-seal.json (tools/bench/seal-compare), in
docs/performance.md; each JSON holds its rows (figure, value, target, met) as the bench that
measured them judged them. <!-- policy-spread:begin/end --> from docs/policy/spread.json
(deploy/policy-cycle --runs 3, tools/eval/spread.py), and the earlier recipes': <!--
policy-spread-ensemble:begin/end --> from docs/policy/spread-ensemble.json, <!--
policy-spread-one-network:begin/end --> from docs/policy/spread-one-network.json and <!--
policy-spread-target-step:begin/end --> from docs/policy/spread-target-step.json, in
docs/guides/policy.md. <!-- step-response:begin/end --> from bench-results.json's "step" (tether-bench-step), in
services/servo/README.md. <!-- two-host:begin/end --> from bench-two-host.json (tools/bench/two-host-clock), in
docs/performance.md and services/clock/README.md. <!-- two-host-session:begin/end --> from
bench-two-host-session.json (tools/bench/two-host-session), in docs/performance.md and
deploy/two-host/README.md. <!-- webxr:begin/end --> from bench-webxr.json (tools/bench/webxr), in
docs/performance.md and services/device_webxr/README.md. <!-- planner:begin/end --> from bench-planner.json
(tether-bench-planner), in docs/performance.md and services/planner/README.md."""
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


def bench_json_table(name, intro):
    """A bench's own JSON (rows judged by the bench that measured them) under its intro line."""
    d = json.load(open(os.path.join(ROOT, name)))
    return intro(d) + f"; JSON: `{name}`.\n\n" + table(d["rows"], ("met", "**not met**"))


def seal_compare():
    return bench_json_table("bench-seal.json", lambda d: (
        f'`tools/bench/seal-compare`, {d["date"]}, {d["rounds"]} alternating rounds, sealed ({d["software"]}) '
        f'beside the loop before sealing ({d["base"]})'))


def two_host():
    return bench_json_table("bench-two-host.json", lambda d: (
        f'`tools/bench/two-host-clock`, {d["date"]}, {d["runs"]} runs of {d["seconds"]} s on the two-host rig '
        f'(the operator\'s clock {d["truth_us"] / 1e6:.4f} s ahead, `{d["impairment"]}` each way), binaries of '
        f'{d["software"]}'))


def two_host_session():
    return bench_json_table("bench-two-host-session.json", lambda d: (
        f'`tools/bench/two-host-session`, {d["date"]}, {d["runs"]} runs of {d["episodes"]} episodes each way '
        f'(seeds from {d["seed"]}, cameras off; the link `{d["link"]}` each way), binaries of {d["software"]}'))


def webxr():
    return bench_json_table("bench-webxr.json", lambda d: (
        f'`tools/bench/webxr`, {d["date"]}, {d["runs"]} runs of {d["seconds"]:.0f} s of frames from headless Chromium '
        f'with IWER (an emulated Quest 3) on loopback, binaries of {d["software"]}'))


def planner():
    return bench_json_table("bench-planner.json", lambda d: (
        f'`tether-bench-planner`, {d["date"]}, {d["pairs"]} random start/goal pairs per arm around the pillar '
        f'(seed {d["seed"]}), planned and executed in lockstep, judged by MuJoCo, binaries of {d["software"]}'))


def step_response():
    d = json.load(open(os.path.join(ROOT, "bench-results.json")))
    st = d["step"]
    out = [f'`tether-bench-step` (in `tools/bench/run-all`, {d["machine"]["date"]}): a {st["step_m"] * 1e3:.0f} mm step of the '
           f'target along y, {st["robot"]}, targets at {st["rate_hz"]:.0f} Hz, one limit relaxed at a time. Times to 50 % / 90 % '
           "of the step [ms]; the limits set in the step's commands (share).", "",
           "| variant | what | servo command 50 / 90 % | follower TCP 50 / 90 % | follower overshoot | limits set |",
           "|---|---|---|---|---|---|"]
    for r in st["runs"]:
        limits = ", ".join(f"{k} {v * 100:.0f} %" for k, v in r["limit_share"].items() if v >= 0.01) or "none"
        out.append(f'| {r["variant"]} | {r["what"]} | {r["command_t50_ms"]:.0f} / {r["command_t90_ms"]:.0f} | '
                   f'{r["state_t50_ms"]:.0f} / {r["state_t90_ms"]:.0f} | {r["overshoot_mm"]:.1f} mm | {limits} |')
    return "\n".join(out)


def policy_spread(name):
    def make():
        sys.path.insert(0, os.path.join(ROOT, "tools", "eval"))
        import spread  # the same renderer that wrote OUT/spread.md

        return "\n".join(spread.markdown(json.load(open(os.path.join(ROOT, "docs", "policy", name)))))

    return make


BLOCKS = {"bench-results": bench_results, "seal-compare": seal_compare, "step-response": step_response,
          "two-host": two_host, "two-host-session": two_host_session, "webxr": webxr, "planner": planner,
          "policy-spread": policy_spread("spread.json"),
          # the earlier recipes' spreads, kept as the baselines they were: two members without
          # goal_pos_rel (fourth pass), one network on 30-step target_ahead chunks (third pass),
          # 5-step target_step chunks (second pass)
          "policy-spread-ensemble": policy_spread("spread-ensemble.json"),
          "policy-spread-one-network": policy_spread("spread-one-network.json"),
          "policy-spread-target-step": policy_spread("spread-target-step.json")}
DOCS = [os.path.join(ROOT, "docs", "performance.md"), os.path.join(ROOT, "docs", "guides", "policy.md"),
        os.path.join(ROOT, "services", "servo", "README.md"), os.path.join(ROOT, "services", "clock", "README.md"),
        os.path.join(ROOT, "deploy", "two-host", "README.md"), os.path.join(ROOT, "services", "device_webxr", "README.md"),
        os.path.join(ROOT, "services", "planner", "README.md")]


def render(text, doc):
    found = 0
    for name, make in BLOCKS.items():
        begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
        if begin not in text and end not in text:
            continue
        if begin not in text or end not in text:
            raise SystemExit(f"tables.py: {doc}: {begin} without its end, or the other way round")
        found += 1
        head, rest = text.split(begin, 1)
        _, tail = rest.split(end, 1)
        text = head + begin + "\n" + make() + "\n" + end + tail
    if not found:
        raise SystemExit(f"tables.py: {doc} has no generated block")
    return text


def main():
    if len(sys.argv) < 2 or sys.argv[1] not in ("write", "check"):
        raise SystemExit(__doc__)
    failed = False
    for doc in sys.argv[2:] or DOCS:
        text = open(doc).read()
        new = render(text, doc)
        if sys.argv[1] == "write":
            if new != text:
                open(doc, "w").write(new)
            print(f"tables: {doc} current")
        elif new != text:
            print(f"tables: {doc} differs from the JSON: run tools/bench/tables.py write")
            failed = True
        else:
            print(f"tables: {doc} matches its JSON")
    sys.exit(1 if failed else 0)

main()
