#!/usr/bin/env python3
"""make test's runner: cmocka unit tests, then the end-to-end suite against
the normal build and against the ASan+UBSan build, then the fuzz corpus and
crashes replayed through the ASan+UBSan replay builds of the fuzz harnesses
(one PASS/FAIL per harness).  Ends with the line 'N passed, N failed'.
Exit status 1 if anything failed.

    python3 tests/run_all.py [-k substring] [--no-asan] [--only unit|e2e|fuzz]
"""
import argparse
import glob
import importlib.util
import os
import re
import subprocess
import sys
import time
import traceback
import unittest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(REPO, "tests", "e2e"))

passed = failed = skipped = 0
failures = []


def record(name, ok, detail=""):
    global passed, failed
    if ok:
        passed += 1
        print("PASS %s" % name, flush=True)
    else:
        failed += 1
        failures.append(name)
        print("FAIL %s\n%s" % (name, detail), flush=True)


def record_skip(name, reason):
    """A test whose input is not on this machine (tests do not skip in CI:
    there a missing input is their failure)."""
    global skipped
    skipped += 1
    print("SKIP %s: %s" % (name, reason), flush=True)


def run_unit(kfilter):
    for binary in sorted(glob.glob(os.path.join(REPO, "build", "tests", "test_*"))):
        if binary.endswith(".d") or not os.access(binary, os.X_OK):
            continue
        name = os.path.basename(binary)
        if kfilter and kfilter not in name:
            continue
        t0 = time.time()
        p = subprocess.run([binary], cwd=REPO, capture_output=True, text=True, timeout=600)
        out = p.stdout + p.stderr
        # cmocka: "[  PASSED  ] N test(s)." and "[  FAILED  ] N test(s), listed below:"
        m_ok = re.search(r"\[  PASSED  \] (\d+) test", out)
        m_bad = re.search(r"\[  FAILED  \] (\d+) test", out)
        n_ok = int(m_ok.group(1)) if m_ok else 0
        n_bad = int(m_bad.group(1)) if m_bad else 0
        if p.returncode != 0 and n_bad == 0:
            n_bad = 1
        for line in out.splitlines():
            if line.startswith("[       OK ]"):
                record("unit/%s/%s" % (name, line.split()[-1]), True)
            elif line.startswith("[  FAILED  ]") and "test(s)" not in line:
                record("unit/%s/%s" % (name, line.split()[-1]), False, out[-3000:])
        listed_bad = sum(1 for f in failures if f.startswith("unit/%s/" % name))
        if n_bad > listed_bad:
            for _ in range(n_bad - listed_bad):
                record("unit/%s" % name, False, out[-3000:])
        print("  (%s: %d ok, %d failed, %.1fs)" % (name, n_ok, n_bad, time.time() - t0))


def load_e2e_modules():
    mods = []
    for path in sorted(glob.glob(os.path.join(REPO, "tests", "e2e", "test_*.py"))):
        name = os.path.splitext(os.path.basename(path))[0]
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        mods.append((name, mod))
    return mods


def run_e2e(label, binary, kfilter, sanitized):
    os.environ["SPLATD_BIN"] = binary
    os.environ["SPLATD_SANITIZED"] = "1" if sanitized else "0"
    for modname, mod in load_e2e_modules():
        for fname in sorted(n for n in dir(mod) if n.startswith("test_")):
            fn = getattr(mod, fname)
            full = "%s/%s/%s" % (label, modname, fname)
            if kfilter and kfilter not in full:
                continue
            if sanitized and getattr(fn, "skip_sanitized", False):
                continue
            t0 = time.time()
            try:
                fn()
                record(full + " (%.1fs)" % (time.time() - t0), True)
            except unittest.SkipTest as e:
                record_skip(full, e)
            except Exception:
                record(full, False, traceback.format_exc()[-4000:])


SANITIZER_REPORT = re.compile(r"ERROR: (Address|Leak|Undefined)Sanitizer|runtime error:|"
                              r"SUMMARY: \w+Sanitizer")


def run_fuzz_replay(kfilter):
    """Each harness in tests/fuzz/ replays its corpus and its crashes
    (tests/fuzz/crashes/<harness>/) once; a sanitizer report, an abort or a
    non-zero exit fails it (docs/testing.md, "Fuzzing")."""
    for src in sorted(glob.glob(os.path.join(REPO, "tests", "fuzz", "fuzz_*.c"))):
        harness = os.path.splitext(os.path.basename(src))[0]
        name = harness[len("fuzz_"):]
        full = "fuzz/%s" % name
        if kfilter and kfilter not in full:
            continue
        binary = os.path.join(REPO, "build-asan", "fuzz", harness)
        if not os.access(binary, os.X_OK):
            record(full, False, "%s is not built (make test builds it)" % binary)
            continue
        dirs = [d for d in (os.path.join(REPO, "tests", "fuzz", "corpus", name),
                            os.path.join(REPO, "tests", "fuzz", "crashes", name))
                if os.path.isdir(d)]
        # Full stacks for every allocation, so that tests/fuzz/lsan.supp can
        # name the library function that leaks (libnetcdf has no frame
        # pointers to unwind through).
        env = dict(os.environ)
        env["ASAN_OPTIONS"] = "fast_unwind_on_malloc=0"
        env["LSAN_OPTIONS"] = "suppressions=" + os.path.join(REPO, "tests", "fuzz", "lsan.supp")
        t0 = time.time()
        try:
            p = subprocess.run([binary] + dirs, cwd=REPO, capture_output=True, text=True,
                               errors="replace", timeout=600, env=env)
        except subprocess.TimeoutExpired:
            record(full, False, "replay did not finish within 600 s")
            continue
        out = p.stdout + p.stderr
        n = len(re.findall(r"^replay \S+ \(", p.stdout, re.M))
        ok = p.returncode == 0 and not SANITIZER_REPORT.search(out) and n > 0
        record("%s (%d inputs, %.1fs)" % (full, n, time.time() - t0) if ok else full, ok,
               out[-4000:])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("-k", default="")
    ap.add_argument("--no-asan", action="store_true")
    ap.add_argument("--only", choices=["unit", "e2e", "fuzz"])
    ap.add_argument("--bin", help="run the e2e suite once against this splatd binary")
    a = ap.parse_args()
    if a.only in (None, "unit"):
        run_unit(a.k)
    if a.only in (None, "e2e") and a.bin:
        run_e2e("e2e", os.path.abspath(a.bin), a.k, "asan" in a.bin)
    elif a.only in (None, "e2e"):
        run_e2e("e2e", os.path.join(REPO, "bin", "splatd"), a.k, False)
        asan = os.path.join(REPO, "build-asan", "bin", "splatd")
        if not a.no_asan and os.path.exists(asan):
            run_e2e("e2e-asan", asan, a.k, True)
    if a.only in (None, "fuzz") and not a.no_asan and not a.bin:
        run_fuzz_replay(a.k)
    if failures:
        print("\nfailed:\n  " + "\n  ".join(failures))
    print("%d passed, %d failed" % (passed, failed) + (", %d skipped" % skipped if skipped else ""))
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
