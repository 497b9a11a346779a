#!/usr/bin/env python3
"""make fuzz's runner: runs every libFuzzer harness in DIR for FUZZ_SECONDS
(default 60) each, one after the other (the machine has few cores), on a
working copy of its seed corpus (tests/fuzz/corpus/<harness>/ is not
touched), and prints executions, exec/s, coverage and crashes per harness.
A crash, leak or sanitizer report found is copied to
tests/fuzz/crashes/<harness>/ (commit it: make test replays it).

    python3 tests/fuzz/run_fuzz.py build-fuzz/fuzz [harness ...]
"""
import glob
import os
import re
import shutil
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))


def main():
    bindir = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else "build-fuzz/fuzz")
    only = sys.argv[2:]
    seconds = int(os.environ.get("FUZZ_SECONDS", "60"))
    work = os.path.join(os.path.dirname(bindir), "fuzz-work")
    rows = []
    for binary in sorted(glob.glob(os.path.join(bindir, "fuzz_*"))):
        if binary.endswith(".d"):
            continue
        name = os.path.basename(binary)[len("fuzz_"):]
        if only and name not in only:
            continue
        corpus = os.path.join(work, name, "corpus")
        artifacts = os.path.join(work, name, "artifacts") + "/"
        os.makedirs(corpus, exist_ok=True)
        os.makedirs(artifacts, exist_ok=True)
        for seed in glob.glob(os.path.join(HERE, "corpus", name, "*")):
            shutil.copy(seed, corpus)
        before = set(os.listdir(artifacts))
        log = os.path.join(work, name, "fuzz.log")
        cmd = [binary, corpus, "-max_total_time=%d" % seconds, "-print_final_stats=1",
               "-artifact_prefix=" + artifacts, "-timeout=120", "-rss_limit_mb=4096",
               "-max_len=%d" % (65536 if name != "netcdf" else 131072)]
        dictionary = os.path.join(HERE, name + ".dict")
        if os.path.exists(dictionary):
            cmd.append("-dict=" + dictionary)
        print("fuzz %s: %s s ..." % (name, seconds), flush=True)
        # Leaks inside libraries are suppressed by name (tests/fuzz/lsan.supp);
        # naming a libnetcdf function needs full stacks on every allocation,
        # which costs the netCDF harness little next to its reader process.
        env = dict(os.environ)
        # libFuzzer ends with _exit (no atexit), so the harness's temp data
        # root goes under the work dir and is removed here.
        tmp = os.path.join(work, name, "tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        os.makedirs(tmp)
        env["TMPDIR"] = tmp
        env["LSAN_OPTIONS"] = "suppressions=" + os.path.join(HERE, "lsan.supp")
        if name == "netcdf":
            env["ASAN_OPTIONS"] = "fast_unwind_on_malloc=0"
        t0 = time.time()
        with open(log, "w") as f:
            rc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, cwd=REPO,
                                env=env).returncode
        elapsed = time.time() - t0
        shutil.rmtree(tmp, ignore_errors=True)
        text = open(log, errors="replace").read()
        execs = re.findall(r"stat::number_of_executed_units:\s*(\d+)", text)
        cov = re.findall(r"cov: (\d+) ft: (\d+)", text)
        execs = int(execs[-1]) if execs else 0
        found = sorted(set(os.listdir(artifacts)) - before)
        crashes = [a for a in found if not a.startswith(("timeout-", "oom-", "slow-unit-"))]
        keep = os.path.join(HERE, "crashes", name)
        for a in crashes:
            os.makedirs(keep, exist_ok=True)
            shutil.copy(os.path.join(artifacts, a), keep)
        others = [a for a in found if a not in crashes]
        rows.append((name, execs, execs / elapsed if elapsed else 0, cov[-1] if cov else ("?", "?"),
                     len(crashes), others, rc, log))
    print()
    print("%-10s %12s %9s %8s %8s %8s  %s" % ("harness", "executions", "exec/s", "cov", "ft",
                                             "crashes", "log"))
    bad = 0
    for name, execs, rate, (cov, ft), ncrash, others, rc, log in rows:
        note = ("  (also: %s)" % ", ".join(others)) if others else ""
        if rc != 0 and not ncrash:
            note += "  (libFuzzer exited %d: see the log)" % rc
            bad += 1
        print("%-10s %12d %9.1f %8s %8s %8d  %s%s" % (
            name, execs, rate, cov, ft, ncrash, os.path.relpath(log, REPO), note))
        bad += ncrash
    if any(r[4] for r in rows):
        print("\n%d crash input(s) copied to tests/fuzz/crashes/<harness>/" % sum(r[4] for r in rows))
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
