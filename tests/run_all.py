#!/usr/bin/env python3
"""make test's runner.  Ends with the line 'N passed, N failed'; exit status
1 if anything failed.

    python3 tests/run_all.py [-k substring] [--no-asan | --asan-only]
                             [--only unit|e2e|fuzz] [--bin splatd] [--jobs N]

What runs (docs/testing.md, "Build and tests"):
  unit       every cmocka binary of the normal build (build/tests/) and of the
             ASan+UBSan build (build-asan/tests/): the unit tests are cheap and
             the two compilers and optimisers differ, so both run.
  e2e-asan   every end-to-end test once, against the ASan+UBSan splatd and
             splatview (build-asan/bin/): a sanitized run checks everything
             a normal run does (same code, same assertions) and also catches
             memory errors, leaks and undefined behaviour, so running the
             suite a second time against the normal build would add time and
             no check.
  e2e        the tests that cannot run sanitized (marked skip_sanitized: a
             memory-growth bound that ASan's quarantine defeats), against
             the normal build (bin/).
  fuzz       the fuzz corpus and crashes replayed through the sanitized
             replay builds of the harnesses (one PASS/FAIL per harness).
--no-asan runs the unit binaries and every end-to-end test against the
normal build only (quick targeted runs: -k SUBSTRING --no-asan); --asan-only
only the sanitized builds (unit-asan, e2e-asan, fuzz).

--jobs N runs the work in N processes: a unit binary, an e2e module or a fuzz
harness is one piece of work.  Every splatd picks its own free port and
temporary folders (tests/e2e/harness.py), so modules do not share state.
The modules in SERIAL measure time (frame latency, fairness, pacing) and
would fail when another test takes the CPU: they run alone, after the rest.
"""
import argparse
import glob
import importlib.util
import json
import os
import re
import subprocess
import sys
import time
import traceback
import unittest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(REPO, "tests", "e2e"))

# Timing-sensitive modules: each runs with nothing else running.  (Frame
# latency and fairness, pacing, PING round trips under load, the reader's
# 2 s timeout on a crashing file, an X client playing at 5 fps.)
SERIAL = {"test_parallel_server", "test_hostile_clients", "test_remote_path", "test_animate",
          "test_prefetch", "test_hostile_use", "test_hostile_files", "test_x11_trex",
          "test_x11_remote", "test_render_concurrent", "test_fair_gate"}

NORMAL_SPLATD = os.path.join(REPO, "bin", "splatd")
NORMAL_SPLATVIEW = os.path.join(REPO, "bin", "splatview")
ASAN_SPLATD = os.path.join(REPO, "build-asan", "bin", "splatd")
ASAN_SPLATVIEW = os.path.join(REPO, "build-asan", "bin", "splatview")
# Seconds each piece took in the last run (longest first next time).
TIMES_FILE = os.path.join(REPO, "build-asan", "test-times.json")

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


# ---- the pieces of work ----------------------------------------------------

def run_unit_binary(label, binary):
    name = os.path.basename(binary)
    t0 = time.time()
    env = dict(os.environ)
    env.setdefault("ASAN_OPTIONS", "detect_leaks=1:abort_on_error=0")
    env.setdefault("UBSAN_OPTIONS", "print_stacktrace=1:halt_on_error=1")
    try:
        p = subprocess.run([binary], cwd=REPO, capture_output=True, text=True, errors="replace",
                           timeout=600, env=env)
    except subprocess.TimeoutExpired:
        record("%s/%s" % (label, name), False, "did not finish within 600 s")
        return
    out = p.stdout + p.stderr
    # cmocka: "[  PASSED  ] N test(s)." and "[  FAILED  ] N test(s), listed below:"
    m_ok = re.search(r"\[  PASSED  \] (\d+) test", out)
    m_bad = re.search(r"\[  FAILED  \] (\d+) test", out)
    n_ok = int(m_ok.group(1)) if m_ok else 0
    n_bad = int(m_bad.group(1)) if m_bad else 0
    sanitizer = SANITIZER_REPORT.search(out)
    if (p.returncode != 0 or sanitizer) and n_bad == 0:
        n_bad = 1
    listed_bad = set()  # cmocka names a failed test twice: when it fails, and in the list
    for line in out.splitlines():
        if line.startswith("[       OK ]"):
            record("%s/%s/%s" % (label, name, line.split()[-1]), True)
        elif line.startswith("[  FAILED  ]") and "test(s)" not in line:
            test = line.split()[-1]
            if test not in listed_bad:
                listed_bad.add(test)
                record("%s/%s/%s" % (label, name, test), False, out[-3000:])
    for _ in range(n_bad - len(listed_bad)):
        record("%s/%s" % (label, name), False, out[-3000:])
    print("  (%s/%s: %d ok, %d failed, %.1fs)" % (label, name, n_ok, n_bad, time.time() - t0))


def load_module(name):
    path = os.path.join(REPO, "tests", "e2e", name + ".py")
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def run_e2e_module(label, modname, splatd, splatview, sanitized, kfilter, which):
    """which: "all", "sanitizable" (not marked skip_sanitized) or
    "unsanitizable" (only those marked)."""
    os.environ["SPLATD_BIN"] = splatd
    os.environ["SPLATVIEW_BIN"] = splatview
    os.environ["SPLATD_SANITIZED"] = "1" if sanitized else "0"
    mod = load_module(modname)
    for fname in sorted(n for n in dir(mod) if n.startswith("test_")):
        fn = getattr(mod, fname)
        full = "%s/%s/%s" % (label, modname, fname)
        if kfilter and kfilter not in full:
            continue
        unsanitizable = getattr(fn, "skip_sanitized", False)
        if (which == "sanitizable" and unsanitizable) or \
           (which == "unsanitizable" and not unsanitizable):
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


def run_fuzz_harness(harness):
    """A harness replays its corpus and its crashes (tests/fuzz/crashes/<harness>/)
    once; a sanitizer report, an abort or a non-zero exit fails it
    (docs/testing.md, "Fuzzing (tests/fuzz/)")."""
    name = harness[len("fuzz_"):]
    full = "fuzz/%s" % name
    binary = os.path.join(REPO, "build-asan", "fuzz", harness)
    if not os.access(binary, os.X_OK):
        record(full, False, "%s is not built (make test builds it)" % binary)
        return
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
        return
    out = p.stdout + p.stderr
    n = len(re.findall(r"^replay \S+ \(", p.stdout, re.M))
    ok = p.returncode == 0 and not SANITIZER_REPORT.search(out) and n > 0
    record("%s (%d inputs, %.1fs)" % (full, n, time.time() - t0) if ok else full, ok,
           out[-4000:])


def run_piece(piece, kfilter):
    kind = piece["kind"]
    if kind == "unit":
        run_unit_binary(piece["label"], piece["binary"])
    elif kind == "e2e":
        run_e2e_module(piece["label"], piece["module"], piece["splatd"], piece["splatview"],
                       piece["sanitized"], kfilter, piece["which"])
    else:
        run_fuzz_harness(piece["harness"])


# ---- the plan --------------------------------------------------------------

def unit_pieces(label, build, kfilter):
    out = []
    for binary in sorted(glob.glob(os.path.join(REPO, build, "tests", "test_*"))):
        if binary.endswith(".d") or not os.access(binary, os.X_OK):
            continue
        name = os.path.basename(binary)
        if kfilter and kfilter not in "%s/%s" % (label, name) and kfilter not in name:
            continue
        out.append(dict(kind="unit", label=label, binary=binary, name=name,
                        key="%s/%s" % (label, name)))
    return out


def e2e_pieces(label, splatd, splatview, sanitized, which, kfilter):
    out = []
    for path in sorted(glob.glob(os.path.join(REPO, "tests", "e2e", "test_*.py"))):
        mod = os.path.splitext(os.path.basename(path))[0]
        if kfilter:
            # Cheap pre-filter on the module's text; the test names are
            # matched exactly when the module runs.
            with open(path) as f:
                text = f.read()
            full_prefix = "%s/%s/" % (label, mod)
            if kfilter not in full_prefix and kfilter not in text and not any(
                    kfilter in full_prefix + n
                    for n in re.findall(r"^def (test_\w+)", text, re.M)):
                continue
        if which == "unsanitizable":
            with open(path) as f:
                if ".skip_sanitized = True" not in f.read():
                    continue
        out.append(dict(kind="e2e", label=label, module=mod, name=mod, splatd=splatd,
                        splatview=splatview, sanitized=sanitized, which=which,
                        key="%s/%s" % (label, mod)))
    return out


def fuzz_pieces(kfilter):
    out = []
    for src in sorted(glob.glob(os.path.join(REPO, "tests", "fuzz", "fuzz_*.c"))):
        harness = os.path.splitext(os.path.basename(src))[0]
        if kfilter and kfilter not in "fuzz/%s" % harness[len("fuzz_"):]:
            continue
        out.append(dict(kind="fuzz", harness=harness, name=harness, key="fuzz/" + harness))
    return out


def plan(a):
    pieces = []
    normal = not a.asan_only
    asan = not a.no_asan
    if a.only in (None, "unit"):
        if normal:
            pieces += unit_pieces("unit", "build", a.k)
        if asan:
            pieces += unit_pieces("unit-asan", "build-asan", a.k)
    if a.only in (None, "e2e"):
        if a.bin:
            b = os.path.abspath(a.bin)
            san = "asan" in b
            pieces += e2e_pieces("e2e", b, ASAN_SPLATVIEW if san else NORMAL_SPLATVIEW, san,
                                 "sanitizable" if san else "all", a.k)
        elif not asan:
            pieces += e2e_pieces("e2e", NORMAL_SPLATD, NORMAL_SPLATVIEW, False, "all", a.k)
        else:
            pieces += e2e_pieces("e2e-asan", ASAN_SPLATD, ASAN_SPLATVIEW, True, "sanitizable",
                                 a.k)
            if normal:
                pieces += e2e_pieces("e2e", NORMAL_SPLATD, NORMAL_SPLATVIEW, False,
                                     "unsanitizable", a.k)
    if a.only in (None, "fuzz") and asan and not a.bin:
        pieces += fuzz_pieces(a.k)
    return pieces


def load_times():
    try:
        with open(TIMES_FILE) as f:
            return json.load(f)
    except (OSError, ValueError):
        return {}


def save_times(times):
    try:
        os.makedirs(os.path.dirname(TIMES_FILE), exist_ok=True)
        with open(TIMES_FILE, "w") as f:
            json.dump(times, f, indent=0, sort_keys=True)
    except OSError:
        pass


def guess_seconds(piece):
    """Without a last run (a fresh clone): the larger the test source, the
    longer it runs, roughly (the X client modules are the largest)."""
    if piece["kind"] == "e2e":
        src = os.path.join(REPO, "tests", "e2e", piece["module"] + ".py")
    elif piece["kind"] == "unit":
        src = os.path.join(REPO, "tests", "unit", piece["name"] + ".c")
    else:
        src = os.path.join(REPO, "tests", "fuzz", piece["harness"] + ".c")
    try:
        return os.path.getsize(src) / 1000.0
    except OSError:
        return 1.0


RESULT = "@@run_all-result "


def run_parallel(pieces, jobs, kfilter):
    """Runs each piece in its own `run_all.py --piece` process, at most jobs
    at once, longest first (by the last run's times); SERIAL pieces alone,
    after the others.  A piece's output is printed whole when it ends."""
    global passed, failed, skipped
    times = load_times()
    par = [p for p in pieces if p["name"] not in SERIAL]
    ser = [p for p in pieces if p["name"] in SERIAL]
    par.sort(key=lambda p: -times.get(p["key"], guess_seconds(p)))
    stage_t = {}

    def launch(p):
        cmd = [sys.executable, os.path.abspath(__file__), "--piece", json.dumps(p)]
        if kfilter:
            cmd += ["-k", kfilter]
        return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, errors="replace")

    def finish(p, proc, t0):
        global passed, failed, skipped
        out, _ = proc.communicate()
        dt = time.time() - t0
        times[p["key"]] = round(dt, 1)
        lines = out.splitlines()
        res = None
        for line in lines:
            if line.startswith(RESULT):
                res = json.loads(line[len(RESULT):])
        print("\n".join(l for l in lines if not l.startswith(RESULT)), flush=True)
        if res is None or proc.returncode not in (0, 1):
            record(p["key"], False, "runner process exited %s without a result" % proc.returncode)
        else:
            passed += res["passed"]
            failed += res["failed"]
            skipped += res["skipped"]
            failures.extend(res["failures"])
        stage = p["key"].split("/")[0]
        stage_t[stage] = stage_t.get(stage, 0.0) + dt

    t_start = time.time()
    running = []
    queue = list(par)
    while queue or running:
        while queue and len(running) < jobs:
            p = queue.pop(0)
            running.append((p, launch(p), time.time()))
        time.sleep(0.05)
        for item in list(running):
            if item[1].poll() is not None:
                running.remove(item)
                finish(*item)
    t_par = time.time() - t_start
    t_start = time.time()
    for p in ser:
        finish(p, launch(p), time.time())
    t_ser = time.time() - t_start
    save_times(times)
    split = ", ".join("%s %.0f s" % kv for kv in sorted(stage_t.items()))
    print("\ntimes: %.0f s in %d processes (%d pieces), then %.0f s alone (%d pieces); "
          "summed per stage: %s" % (t_par, jobs, len(par), t_ser, len(ser), split))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("-k", default="")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--no-asan", action="store_true", help="the normal build only")
    g.add_argument("--asan-only", action="store_true", help="the sanitized builds only")
    ap.add_argument("--only", choices=["unit", "e2e", "fuzz"])
    ap.add_argument("--bin", help="run the e2e suite once against this splatd binary")
    ap.add_argument("--jobs", type=int, default=1, help="processes to run pieces in")
    ap.add_argument("--piece", help=argparse.SUPPRESS)  # one piece, in a child process
    a = ap.parse_args()
    if a.piece:
        run_piece(json.loads(a.piece), a.k)
        print(RESULT + json.dumps(dict(passed=passed, failed=failed, skipped=skipped,
                                       failures=failures)), flush=True)
        sys.exit(1 if failed else 0)
    pieces = plan(a)
    if a.jobs > 1:
        run_parallel(pieces, a.jobs, a.k)
    else:
        for p in pieces:
            run_piece(p, a.k)
    if failures:
        print("\nfailed:\n  " + "\n  ".join(failures))
    print("%d passed, %d failed" % (passed, failed) + (", %d skipped" % skipped if skipped else ""))
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
