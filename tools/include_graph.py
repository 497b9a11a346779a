#!/usr/bin/env python3
"""Who includes whom, by wing (docs/design.md, "The wings").

    python3 tools/include_graph.py          # wing -> wing arrows with counts
    python3 tools/include_graph.py -v       # and the file -> file arrows
    python3 tools/include_graph.py --lines  # lines of C per wing

A wing is a folder: server/<wing>/, client/, proto/, shared/.  An arrow
A -> B counts the #include "B/..." lines in A's files."""
import collections
import glob
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
INC = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.M)


def wing_of(path):
    parts = path.split("/")
    if parts[0] == "server" and len(parts) > 2:
        return parts[1]
    return parts[0] if parts[0] in ("client", "proto", "shared") else None


def sources():
    for pattern in ("server/*/*.[ch]", "client/*.[ch]", "proto/*.[ch]", "shared/*.[ch]"):
        for f in sorted(glob.glob(os.path.join(ROOT, pattern))):
            yield os.path.relpath(f, ROOT)


def arrows():
    out = collections.defaultdict(list)
    for f in sources():
        with open(os.path.join(ROOT, f)) as fh:
            for inc in INC.findall(fh.read()):
                a, b = wing_of(f), wing_of(inc)
                if b and a != b:
                    out[(a, b)].append((f, inc))
    return out


def main():
    if "--lines" in sys.argv:
        lines = collections.Counter()
        files = collections.Counter()
        for f in sources():
            with open(os.path.join(ROOT, f)) as fh:
                lines[wing_of(f)] += sum(1 for _ in fh)
            files[wing_of(f)] += 1
        for w in sorted(lines):
            print("%-9s %3d files %6d lines" % (w, files[w], lines[w]))
        return
    for (a, b), incs in sorted(arrows().items()):
        print("%-9s -> %-9s %3d" % (a, b, len(incs)))
        if "-v" in sys.argv:
            for f, inc in incs:
                print("      %s -> %s" % (f, inc))


if __name__ == "__main__":
    main()
