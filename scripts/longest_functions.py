#!/usr/bin/env python3
"""The longest functions of src/ (lines from the header to the closing brace), at a commit.

  scripts/longest_functions.py [REV] [-n N] [--over L]

REV defaults to the work tree. A function is a line that opens a body with `) {` (or `) const {`,
`) override {`, ...) outside a string, at any indentation, that is not a control statement or a
lambda; its length runs to the brace that closes it. A heuristic for C++ as this repository
writes it (clang-format'ed), good enough to rank functions; --over L exits 1 when one is longer
than L lines and the comment block above its header gives no reason ("long: ...").
"""
import argparse
import re
import subprocess
import sys

CONTROL = re.compile(r"^\s*(if|for|while|switch|catch|else|do|try)\b|\[[^\]]*\]\s*\(.*\)\s*(mutable\s*)?(->\s*[\w:<>]+\s*)?\{\s*$")
HEADER_END = re.compile(r"\)\s*(const\s*)?(noexcept\s*)?(override\s*)?(final\s*)?(->\s*[\w:<>&*\s]+)?\{\s*(//.*)?$")


def files_at(rev):
    if rev is None:
        out = subprocess.run(["git", "ls-files", "src"], capture_output=True, text=True, check=True)
        names = out.stdout.split()
        return {n: open(n, encoding="utf-8").read() for n in names if n.endswith((".cpp", ".hpp"))}
    out = subprocess.run(["git", "ls-tree", "-r", "--name-only", rev, "src"], capture_output=True,
                         text=True, check=True)
    res = {}
    for n in out.stdout.split():
        if n.endswith((".cpp", ".hpp")):
            res[n] = subprocess.run(["git", "show", f"{rev}:{n}"], capture_output=True, text=True,
                                    check=True).stdout
    return res


def strip(line):
    line = re.sub(r'"(\\.|[^"\\])*"', '""', line)
    line = re.sub(r"'(\\.|[^'\\])'", "''", line)
    return line.split("//")[0]


def functions(path, text):
    lines = text.splitlines()
    out = []
    for i, raw in enumerate(lines):
        line = strip(raw)
        if not HEADER_END.search(line) or CONTROL.search(line) or "=" in line.split("(")[0]:
            continue
        # the header may span lines: walk back to its first line (balanced parentheses)
        depth, j = 0, i
        while j >= 0:
            l = strip(lines[j])
            depth += l.count(")") - l.count("(")
            if depth <= 0:
                break
            j -= 1
        head = strip(lines[j]).strip()
        name = re.search(r"([\w:~]+|operator\S+)\s*\(", head)
        if not name or re.match(r"(if|for|while|switch|catch|return)\b", head):
            continue
        # the body: count braces from the header's line
        depth, k = 0, i
        while k < len(lines):
            l = strip(lines[k])
            depth += l.count("{") - l.count("}")
            if depth <= 0 and k >= i:
                break
            k += 1
        # a reason: "long:" in the comment block right above the header
        c, reason = j - 1, False
        while c >= 0 and lines[c].strip().startswith("//"):
            reason = reason or "long:" in lines[c]
            c -= 1
        out.append((k - j + 1, f"{path}:{j + 1}", name.group(1), reason))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("rev", nargs="?")
    ap.add_argument("-n", type=int, default=10)
    ap.add_argument("--over", type=int)
    a = ap.parse_args()
    found = []
    for path, text in files_at(a.rev).items():
        found += functions(path, text)
    found.sort(reverse=True)
    for n, where, name, reason in found[: a.n]:
        print(f"{n:5d}  {name:40s} {where}{'  (long: reason given)' if reason else ''}")
    if a.over is not None:
        bad = [f for f in found if f[0] > a.over and not f[3]]
        if bad:
            print(f"{len(bad)} function(s) over {a.over} lines without a reason", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
