"""Data only from the data root (docs/data.md, "Data only from the data
root"): HDF5 (netCDF-4) files inside the root whose data would come from a
file outside it - external storage, an external link, a virtual dataset -
are refused with ERR 403 naming the feature and the object, and the daemon
keeps serving.  The files are written by tests/tools/gen_hdf5_external.c
with the HDF5 API; the outside values are 1000..1063, the inside ones
0..63.  Without the guard (server/data/hdf5_guard.c) ext_storage.nc, ext_link.nc
and virtual.nc open and RANGE answers "1000 1063": the outside bytes (the
user-defined link made libnetcdf fail, 400, as the FIFO ones made it hang).

Also: a daemon out of file descriptors answers 503 (the machine's state),
not 400 (a damaged file), when it cannot start a reader or open the file
(server/data/nc_reader.c, "A reader process that fails to start")."""
import os
import resource
import shutil
import subprocess
import tempfile
import time

from harness import Server, tool

OUTSIDE_RANGE = "OK 1000 1063 64 0"
INSIDE_RANGE = "OK 0 63 64 0"

REFUSED = {
    "ext_storage.nc": "ext_storage.nc: dataset 'T' uses external storage (its data would be read from "
                      "another file)",
    "ext_link.nc": "ext_link.nc: link 'T' is an external link (its object would be read from another file)",
    "virtual.nc": "virtual.nc: dataset 'T' is a virtual dataset (its data would be read from other files)",
    # in a group, behind a 512-byte user block
    "nested_ub.nc": "nested_ub.nc: dataset 'g/T' uses external storage (its data would be read from "
                    "another file)",
    # targets a FIFO: a check that opened it would block until the reader's
    # bound (then ERR 400 "did not finish")
    "fifo_link.nc": "fifo_link.nc: link 'T' is an external link (its object would be read from another "
                    "file)",
    "fifo_virtual.nc": "fifo_virtual.nc: dataset 'T' is a virtual dataset (its data would be read from "
                       "other files)",
    "ud_link.nc": "ud_link.nc: link 'T' is of a user-defined type (it could reach into another file)",
}

READER_TIMEOUT_S = 5


def make_files():
    tmp = tempfile.mkdtemp(prefix="splatd-hdf5-")
    root, outside = os.path.join(tmp, "root"), os.path.join(tmp, "outside")
    os.makedirs(root)
    os.makedirs(outside)
    subprocess.run([tool("gen_hdf5_external"), root, outside], check=True)
    return tmp, root


def test_files_that_read_other_files_are_refused():
    tmp, root = make_files()
    try:
        with Server(data_root=root, env={"SPLATD_READER_TIMEOUT": str(READER_TIMEOUT_S)}) as s:
            c = s.client()
            for name, text in sorted(REFUSED.items()):
                t0 = time.time()
                st = c.err("OPEN " + name, 403)
                assert st == "ERR 403 " + text, st
                # answered by the check, not by the reader's bound
                assert time.time() - t0 < READER_TIMEOUT_S - 1, (name, time.time() - t0)
                assert c.cmd("PING")[1] == "OK PONG"
                assert c.err("RANGE", 409).startswith("ERR 409 "), "a dataset is open after " + name
            # the controls: plain HDF5 (phony dims, a soft link S -> T) and
            # netCDF-4 made by libnetcdf
            assert c.cmd("OPEN good.nc")[1] == "OK good.nc S 4 4 4 1 0 63"
            assert c.cmd("VAR T")[1] == "OK T 4 4 4 1 0 63"
            assert c.cmd("RANGE")[1] == INSIDE_RANGE
            assert c.cmd("OPEN good4.nc")[1] == "OK good4.nc good 4 4 4 1 0 63"
            assert c.cmd("RANGE")[1] == INSIDE_RANGE
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def test_a_refused_open_keeps_the_open_dataset():
    tmp, root = make_files()
    try:
        with Server(data_root=root) as s:
            c = s.client()
            assert c.cmd("OPEN good4.nc")[1] == "OK good4.nc good 4 4 4 1 0 63"
            c.err("OPEN ext_storage.nc", 403)
            c.err("OPEN virtual.nc", 403)
            assert c.cmd("RANGE")[1] == INSIDE_RANGE
            hist, st = c.cmd("HISTOGRAM 4")
            assert st == "OK 4" and hist == ["BIN 0 15.75 16", "BIN 15.75 31.5 16", "BIN 31.5 47.25 16",
                                           "BIN 47.25 63 16"], (hist, st)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def lowest_free_fd(pid):
    used = {int(n) for n in os.listdir("/proc/%d/fd" % pid)}
    fd = 0
    while fd in used:
        fd += 1
    return fd


def test_out_of_descriptors_is_503_not_a_damaged_file():
    """RLIMIT_NOFILE of the running daemon lowered to its lowest free
    descriptor (prlimit(2): root is held to it too): no descriptor for the
    file, which the daemon opens first, 503 (twice: a refused OPEN takes
    nothing).  Two more (the open walks the path holding a directory while
    it opens the next component): the file opens and the spare reader
    started before takes it, but no next spare starts; one more again: the
    next file opens but no socket pair for its reader, 503.  With the limit
    back the same OPEN works."""
    tmp, root = make_files()
    try:
        with Server(data_root=root) as s:
            c = s.client()
            assert c.cmd("PING")[1] == "OK PONG"
            time.sleep(0.5)  # the spare reader is up, the start-up probe closed
            pid = s.proc.pid
            saved = resource.prlimit(pid, resource.RLIMIT_NOFILE)
            low = lowest_free_fd(pid)
            resource.prlimit(pid, resource.RLIMIT_NOFILE, (low, saved[1]))
            try:
                for _ in range(2):
                    st = c.err("OPEN good4.nc", 503)
                    assert st == ("ERR 503 cannot open good4.nc now: Too many open files; try again later"), st
                resource.prlimit(pid, resource.RLIMIT_NOFILE, (low + 2, saved[1]))
                st = c.cmd("OPEN good4.nc")[1]
                assert st == "OK good4.nc good 4 4 4 1 0 63", st
                resource.prlimit(pid, resource.RLIMIT_NOFILE, (low + 3, saved[1]))
                st = c.err("OPEN good.nc", 503)
                assert st == "ERR 503 cannot start a reader process: Too many open files", st
                assert c.cmd("RANGE")[1] == INSIDE_RANGE  # the open dataset is kept
                assert c.cmd("PING")[1] == "OK PONG"
            finally:
                resource.prlimit(pid, resource.RLIMIT_NOFILE, saved)
            assert c.cmd("OPEN good4.nc")[1] == "OK good4.nc good 4 4 4 1 0 63"
            assert c.cmd("RANGE")[1] == INSIDE_RANGE
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
