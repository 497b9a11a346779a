#!/usr/bin/env python3
"""make bench: splatd side by side with VTK's CPU ray caster.

docs/design.md, "What done means": splatd with 2 workers must be at least
10x faster than vtkFixedPointVolumeRayCastMapper with 2 threads on the same
volume, transfer function and 512x512 image.  For neghip, fuel
(../shared/data) and the synthetic 128^3 and 256^3 volumes of
tests/bench/bench_common.h (rebuilt here from the same definition), both
renderers draw 20 frames of the same rotating views, and this prints the
medians, their ratio and whether the 10x target is met (the two renderers
take turns frame by frame, so that both see the same load from whatever else
runs on the machine; best frames and CPU ms per frame are printed too):

    vtk_vs_splatd <volume> vtk_ms <x> splatd_ms <y> ratio <r>

VTK's time is the mapper's own (GetTimeToDraw: the ray cast and the display
of its image); the wall time of renWin.Render() is printed beside it.
splatd's time is render_ms from its `OK <id> <render_ms> <encode_ms>` replies.

The same picture on both sides: gray colour band over [min, max], opacity
ramp 0 -> 0.4 per unit length (VTK: scalar opacity unit distance = the voxel
spacing), shading on (ka 0.3, kd 0.6, ks 0.3, shininess 20) with splatd's two
lights (key from the upper left at 0.8, fill from the lower right at 0.4,
both fixed to the camera), orthographic camera aimed at the centre whose
view height is the bounding sphere of the voxel centres (splatd's ZOOM 1),
VIEW 0 0 looking along +y with +x right and +z up.  One image per renderer
of neghip goes into /tmp/bench-vtk/ (or --out DIR) to compare by eye.

VTK needs an X server for its OpenGL window: this starts Xvfb on a free
display and stops it at the end (a 16^3 test render in a child process
first: without a usable OpenGL context VTK aborts).  Without VTK (Debian python3-vtk9, with
python3-numpy; tools/deps.sh bench) it prints "skipped: <reason>" and exits 0.

    bench_vtk.py [splatd binary] [--frames N] [--only name] [--out DIR]
"""
import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
SYSTEM_PYTHON = "/usr/bin/python3"  # where Debian's python3-vtk9 and python3-numpy live
IMG = 512
TARGET = 10.0
KA, KD, KS, SHININESS = 0.3, 0.6, 0.3, 20.0
ALPHA_MAX = 0.4  # opacity per unit length at the maximum (splatd's default ramp)
# splatd's default lights (server/render/render.c), in view space: x right, y up,
# z toward the viewer; they follow the camera.
LIGHTS = (((-0.5, 0.5, 1.0), 0.8), ((0.5, -0.5, 1.0), 0.4))


def skipped(reason):
    print("bench_vtk: skipped: %s" % reason, flush=True)
    sys.exit(0)


def import_vtk_numpy():
    """VTK and numpy come from Debian's packages, for the system python; a
    python3 from elsewhere on PATH (pyenv, a venv) hands over to it."""
    try:
        import numpy
        import vtk
        del numpy, vtk  # imported where used; this only checks that they are there
        return
    except ImportError as e:
        missing = str(e)
    here = os.path.realpath(sys.executable)
    if (os.path.exists(SYSTEM_PYTHON) and os.path.realpath(SYSTEM_PYTHON) != here
            and not os.environ.get("SPLATD_BENCH_VTK_REEXEC")):
        os.environ["SPLATD_BENCH_VTK_REEXEC"] = "1"
        sys.stdout.flush()
        os.execv(SYSTEM_PYTHON, [SYSTEM_PYTHON, os.path.abspath(__file__)] + sys.argv[1:])
    skipped("%s (install python3-vtk9 python3-numpy: sh tools/deps.sh bench)" % missing)


def view_of_frame(k):
    """The rotating views of bench_common.h's view_of_frame()."""
    import math
    return 18.0 * k + 7, 25.0 * math.sin(k * 0.7)


# ---- volumes ---------------------------------------------------------------

def data_dir():
    d = os.environ.get("SPLATD_SHARED_DATA")
    return d if d else os.path.join(os.path.dirname(REPO), "shared", "data")


def load_raw(file, n):
    import numpy as np
    path = os.path.join(data_dir(), file)
    a = np.fromfile(path, dtype=np.uint8)
    if a.size != n * n * n:
        raise OSError("%s: %d bytes, expected %d" % (path, a.size, n * n * n))
    return a.reshape(n, n, n)  # [z][y][x], x fastest


def make_synthetic(n, fraction):
    """bench_common.h's make_synthetic() (the volumes every bench draws),
    which this must match byte for byte: 40 Gaussian
    blobs from the same linear congruential generator, a ripple, thresholded
    at the field value of rank (1 - fraction) n^3, so that about `fraction`
    of the voxels are non-zero, scaled to 1..255 above the threshold.  Each
    blob is summed over its own box (exp(-d2) only where d2 < 9, as there),
    in the same blob order, in double; the field is then rounded to float."""
    import numpy as np
    nblob = 40
    s = 12345
    centres, radii = [], []
    for _ in range(nblob):
        c = []
        for _a in range(3):
            s = (s * 1103515245 + 12345) & 0xFFFFFFFF
            c.append((0.15 + 0.7 * ((s >> 8) & 0xFFFF) / 65535.0) * n)
        s = (s * 1103515245 + 12345) & 0xFFFFFFFF
        centres.append(c)
        radii.append((0.05 + 0.08 * ((s >> 8) & 0xFFFF) / 65535.0) * n)
    acc = np.zeros((n, n, n), dtype=np.float64)
    for (cx, cy, cz), r in zip(centres, radii):
        lo = [max(0, int(np.floor(c - 3 * r))) for c in (cx, cy, cz)]
        hi = [min(n, int(np.ceil(c + 3 * r)) + 1) for c in (cx, cy, cz)]
        x = np.arange(lo[0], hi[0], dtype=np.float64) - cx
        y = np.arange(lo[1], hi[1], dtype=np.float64) - cy
        z = np.arange(lo[2], hi[2], dtype=np.float64) - cz
        d2 = (x[None, None, :] * x[None, None, :] + y[None, :, None] * y[None, :, None] +
              z[:, None, None] * z[:, None, None]) / (r * r)
        acc[lo[2]:hi[2], lo[1]:hi[1], lo[0]:hi[0]] += np.where(d2 < 9, np.exp(-d2), 0.0)
        del d2
    i = np.arange(n, dtype=np.float64)
    ripple = (0.15 * np.sin(i * 0.3)[None, None, :] * np.sin(i * 0.25)[None, :, None] *
              np.sin(i * 0.2)[:, None, None])
    acc *= 1 + ripple
    del ripple
    f = acc.astype(np.float32)
    del acc
    k = int((1 - fraction) * f.size)
    thr = np.partition(f.ravel(), k)[k]
    top = f.max()
    t = np.where(f > thr, (f - thr) / np.float32(top - thr), np.float32(0))
    q = np.ceil(t.astype(np.float64) * 255)
    return np.minimum(q, 255).astype(np.uint8)


def volumes(only):
    """(name, uint8 array [z][y][x]); the same list as bench_common.h's
    bench_volumes()."""
    spec = (("neghip", lambda: load_raw("neghip_64x64x64_uint8.raw", 64)),
            ("fuel", lambda: load_raw("fuel_64x64x64_uint8.raw", 64)),
            ("synth128", lambda: make_synthetic(128, 0.25)),
            ("synth256", lambda: make_synthetic(256, 0.15)))
    for name, make in spec:
        if only and name != only:
            continue
        try:
            yield name, make()
        except OSError as e:
            print("bench_vtk: %s: %s (set SPLATD_SHARED_DATA)" % (name, e), flush=True)


# ---- Xvfb --------------------------------------------------------------------

class Xvfb:
    """Xvfb on the first free display from :90; stopped on exit."""

    def __init__(self):
        self.proc = None
        self.display = None

    def __enter__(self):
        exe = shutil.which("Xvfb")
        if not exe:
            raise RuntimeError("Xvfb not installed")
        for n in range(90, 190):
            if os.path.exists("/tmp/.X%d-lock" % n) or os.path.exists("/tmp/.X11-unix/X%d" % n):
                continue
            proc = subprocess.Popen([exe, ":%d" % n, "-screen", "0", "1024x768x24", "-nolisten",
                                     "tcp"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            deadline = time.time() + 15
            while time.time() < deadline and proc.poll() is None:
                if os.path.exists("/tmp/.X11-unix/X%d" % n):
                    self.proc, self.display = proc, ":%d" % n
                    os.environ["DISPLAY"] = self.display
                    return self
                time.sleep(0.05)
            if proc.poll() is None:  # never came up: give up on this one
                proc.terminate()
                proc.wait()
            # else it lost a race for the display: try the next one
        raise RuntimeError("no free X display for Xvfb")

    def __exit__(self, *exc):
        if self.proc and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return False


# ---- VTK ---------------------------------------------------------------------

def camera_frame(az_deg, el_deg):
    """splatd's camera (server/render/view.c): eye direction (centre -> eye) and
    screen up in world coordinates."""
    import math
    az, el = math.radians(az_deg), math.radians(el_deg)
    eye = (math.cos(el) * math.sin(az), -math.cos(el) * math.cos(az), math.sin(el))
    up = (-math.sin(el) * math.sin(az), math.sin(el) * math.cos(az), math.cos(el))
    return eye, up


class VtkScene:
    def __init__(self, vol):
        import numpy as np
        import vtk
        from vtk.util import numpy_support
        nz, ny, nx = vol.shape
        self.n = (nx, ny, nz)
        self.lo, self.hi = float(vol.min()), float(vol.max())
        if not self.hi > self.lo:
            self.hi = self.lo + 1
        img = vtk.vtkImageData()
        img.SetDimensions(nx, ny, nz)
        img.SetSpacing(1.0, 1.0, 1.0)
        img.SetOrigin(0.0, 0.0, 0.0)
        self.flat = np.ascontiguousarray(vol).ravel()  # x fastest, as VTK's point order
        arr = numpy_support.numpy_to_vtk(self.flat, deep=1, array_type=vtk.VTK_UNSIGNED_CHAR)
        img.GetPointData().SetScalars(arr)

        color = vtk.vtkColorTransferFunction()
        color.AddRGBPoint(self.lo, 0.0, 0.0, 0.0)
        color.AddRGBPoint(self.hi, 1.0, 1.0, 1.0)
        opacity = vtk.vtkPiecewiseFunction()
        opacity.AddPoint(self.lo, 0.0)
        opacity.AddPoint(self.hi, ALPHA_MAX)
        prop = vtk.vtkVolumeProperty()
        prop.SetColor(color)
        prop.SetScalarOpacity(opacity)
        # Opacity per unit of length, the unit being the voxel spacing, as
        # splatd's OPACITY (docs/protocol.md): VTK corrects each sample to it.
        prop.SetScalarOpacityUnitDistance(1.0)
        prop.SetInterpolationTypeToLinear()
        prop.ShadeOn()
        prop.SetAmbient(KA)
        prop.SetDiffuse(KD)
        prop.SetSpecular(KS)
        prop.SetSpecularPower(SHININESS)

        vtk.vtkMultiThreader.SetGlobalDefaultNumberOfThreads(2)
        mapper = vtk.vtkFixedPointVolumeRayCastMapper()
        mapper.SetInputData(img)
        mapper.SetNumberOfThreads(2)
        # The full-quality picture every frame: one ray per pixel, a sample
        # per voxel spacing, no down-sampling to meet an update rate.
        mapper.AutoAdjustSampleDistancesOff()
        mapper.SetSampleDistance(1.0)
        mapper.SetImageSampleDistance(1.0)
        mapper.IntermixIntersectingGeometryOff()  # no geometry in the scene
        self.mapper = mapper
        volume = vtk.vtkVolume()
        volume.SetMapper(mapper)
        volume.SetProperty(prop)

        ren = vtk.vtkRenderer()
        ren.SetBackground(0.0, 0.0, 0.0)
        ren.AddVolume(volume)
        ren.AutomaticLightCreationOff()
        ren.TwoSidedLightingOn()  # splatd lights both faces (|N.L|)
        # VTK's volume shader (vtkEncodedGradientShader) adds ka * intensity *
        # ambient colour per light, and a vtkLight's ambient colour is black
        # by default: this colour makes the lights' ambient sum to splatd's
        # single ka.  (Each light's diffuse term is one-sided there, with the
        # normal turned to the viewer; splatd's is |N.L|; both lights are in
        # front, so it is the same for most normals.)
        ambient = 1.0 / sum(intensity for _, intensity in LIGHTS)
        for direction, intensity in LIGHTS:
            light = vtk.vtkLight()
            light.SetAmbientColor(ambient, ambient, ambient)
            light.SetLightTypeToCameraLight()  # camera frame: eye at +z, up +y
            light.SetPosition(*direction)
            light.SetFocalPoint(0.0, 0.0, 0.0)
            light.SetIntensity(intensity)
            light.SetColor(1.0, 1.0, 1.0)
            ren.AddLight(light)
        self.ren = ren
        cam = ren.GetActiveCamera()
        cam.ParallelProjectionOn()
        self.centre = tuple(0.5 * (k - 1) for k in self.n)
        # ZOOM 1: the bounding sphere of the voxel centres fits the short
        # side; ParallelScale is half the view height in world units.
        self.radius = 0.5 * sum((k - 1) ** 2 for k in self.n) ** 0.5
        cam.SetParallelScale(self.radius)
        self.cam = cam

        win = vtk.vtkRenderWindow()
        win.SetSize(IMG, IMG)
        win.AddRenderer(ren)
        win.SetMultiSamples(0)
        self.win = win

    def view(self, az, el):
        eye, up = camera_frame(az, el)
        d = 4 * self.radius + 1
        self.cam.SetFocalPoint(*self.centre)
        self.cam.SetPosition(*(c + d * e for c, e in zip(self.centre, eye)))
        self.cam.SetViewUp(*up)
        self.ren.ResetCameraClippingRange()

    def render(self):
        """-> (wall ms of renWin.Render(), the mapper's own ms)."""
        t0 = time.perf_counter()
        self.win.Render()
        wall = (time.perf_counter() - t0) * 1e3
        return wall, self.mapper.GetTimeToDraw() * 1e3

    def save_png(self, path):
        import vtk
        grab = vtk.vtkWindowToImageFilter()
        grab.SetInput(self.win)
        grab.SetInputBufferTypeToRGB()
        grab.ReadFrontBufferOff()
        grab.Update()
        w = vtk.vtkPNGWriter()
        w.SetFileName(path)
        w.SetInputConnection(grab.GetOutputPort())
        w.Write()

    def close(self):
        self.win.Finalize()


# ---- splatd ------------------------------------------------------------------

class SplatdSession:
    """One connection to splatd with the same volume, transfer function,
    shading and image size as the VTK scene, and WORKERS 2."""

    def __init__(self, server, name, vol, lo, hi):
        nz, ny, nx = vol.shape
        self.server = server
        self.raw = "%s_%dx%dx%d_uint8.raw" % (name, nx, ny, nz)
        vol.tofile(os.path.join(server.data_root, self.raw))
        c = self.c = server.client(timeout=120)
        c.ok("OPEN %s %d %d %d uint8" % (self.raw, nx, ny, nz))
        c.ok("SIZE %d %d" % (IMG, IMG))
        c.ok("WORKERS 2")
        c.ok("COLORMAP %g 0 0 0 %g 1 1 1" % (lo, hi))
        c.ok("OPACITY %g 0 %g %g" % (lo, hi, ALPHA_MAX))
        c.ok("SHADE ON %g %g %g %g" % (KA, KD, KS, SHININESS))

    def view(self, az, el):
        self.c.ok("VIEW %.6f %.6f" % (az, el))

    def render(self):
        """-> (render_ms of the reply, round trip ms of the RENDER)."""
        t0 = time.perf_counter()
        _, _, status = self.c.render()
        rtt = (time.perf_counter() - t0) * 1e3
        return float(status.split()[2]), rtt  # OK <id> <render_ms> <encode_ms>

    def save(self, name):
        self.c.ok("SAVE %s" % name)

    def cpu_s(self):
        """The server's user + system CPU seconds so far (/proc/<pid>/stat)."""
        with open("/proc/%d/stat" % self.server.proc.pid) as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def close(self):
        self.c.close()
        os.unlink(os.path.join(self.server.data_root, self.raw))


def bench_volume(name, vol, frames, server, out_dir, saves):
    """Both renderers, frame by frame in turn (so that both see the same load
    from whatever else runs on the machine) -> a dict of medians."""
    scene = VtkScene(vol)
    sp = None
    try:
        sp = SplatdSession(server, name, vol, scene.lo, scene.hi) if server else None
        # warm-up: VTK's gradients and encoded normals, splatd's
        # classification and normals (both cached afterwards)
        scene.view(*view_of_frame(0))
        scene.render()
        if sp:
            sp.view(*view_of_frame(0))
            sp.render()
        vtk_own, vtk_wall, sp_ms, sp_rtt = [], [], [], []
        vtk_cpu = 0.0
        sp_cpu0 = sp.cpu_s() if sp else 0.0
        for k in range(frames):
            az, el = view_of_frame(k)
            scene.view(az, el)
            c0 = time.process_time()  # every thread of this process: VTK's 2 included
            w, m = scene.render()
            vtk_cpu += time.process_time() - c0
            vtk_wall.append(w)
            vtk_own.append(m)
            if sp:
                sp.view(az, el)
                r, t = sp.render()
                sp_ms.append(r)
                sp_rtt.append(t)
        sp_cpu = (sp.cpu_s() - sp_cpu0) if sp else float("nan")
        for az, el in saves:
            tag = "%s_%%s_az%g_el%g.png" % (name, az, el)
            scene.view(az, el)
            scene.render()
            scene.save_png(os.path.join(out_dir, tag % "vtk"))
            if sp:
                sp.view(az, el)
                sp.save(tag % "splatd")
        nan = float("nan")
        return dict(lo=scene.lo, hi=scene.hi, vtk_ms=statistics.median(vtk_own),
                    vtk_best_ms=min(vtk_own), splatd_best_ms=min(sp_ms) if sp else nan,
                    vtk_wall_ms=statistics.median(vtk_wall), vtk_cpu_ms=1e3 * vtk_cpu / frames,
                    splatd_ms=statistics.median(sp_ms) if sp else nan,
                    splatd_rtt_ms=statistics.median(sp_rtt) if sp else nan,
                    splatd_cpu_ms=1e3 * sp_cpu / frames)
    finally:
        if sp:
            sp.close()
        scene.close()


def psnr_png(a_path, b_path):
    """PSNR (dB) between two same-sized RGB PNGs, read by VTK's reader."""
    import numpy as np
    import vtk
    from vtk.util import numpy_support
    imgs = []
    for p in (a_path, b_path):
        r = vtk.vtkPNGReader()
        r.SetFileName(p)
        r.Update()
        out = r.GetOutput()
        a = numpy_support.vtk_to_numpy(out.GetPointData().GetScalars()).astype(np.float64)
        imgs.append(a[:, :3] if a.ndim == 2 and a.shape[1] >= 3 else a)
    if imgs[0].shape != imgs[1].shape:
        return float("nan")
    mse = float(np.mean((imgs[0] - imgs[1]) ** 2))
    return 99.0 if mse == 0 else 10 * np.log10(255.0 ** 2 / mse)




def probe_vtk_render():
    """Renders a small volume in a child process: without an OpenGL context
    VTK tends to abort the process rather than raise, and then this run
    should say "skipped", not die.  -> None, or the reason it failed."""
    try:
        p = subprocess.run([sys.executable, os.path.abspath(__file__), "--probe"],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=120)
    except subprocess.TimeoutExpired:
        return "a 16^3 test render did not finish in 120 s"
    out = re.sub(r"\x1b\[[0-9;]*m", "", p.stdout.decode("utf-8", "replace"))  # VTK's log colours
    if p.returncode == 0 and "probe ok" in out:
        return None
    tail = " | ".join(line.strip() for line in out.strip().splitlines()[-3:])
    return "a 16^3 test render failed (status %d): %s" % (p.returncode, tail)


def probe_main():
    import numpy as np
    vol = (np.arange(16 ** 3) % 251).astype(np.uint8).reshape(16, 16, 16)
    scene = VtkScene(vol)
    scene.view(0, 0)
    scene.render()
    scene.close()
    print("probe ok")
    return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("splatd", nargs="?", default=os.path.join(REPO, "bin", "splatd"))
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--only", default="", help="neghip, fuel, synth128 or synth256")
    ap.add_argument("--out", default="/tmp/bench-vtk", help="folder for the neghip images")
    ap.add_argument("--probe", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    import_vtk_numpy()
    if a.probe:  # the child of probe_vtk_render(), on the parent's Xvfb
        return probe_main()
    import vtk
    sys.path.insert(0, os.path.join(REPO, "tests", "e2e"))
    from harness import Server

    frames = max(1, a.frames)
    os.makedirs(a.out, exist_ok=True)
    saves = ((0.0, 0.0), (30.0, 20.0))  # VIEW 0 0, and one that shows the turn's sense
    have_splatd = os.access(a.splatd, os.X_OK)
    if not have_splatd:
        print("bench_vtk: %s not built (make bin/splatd): VTK side only" % a.splatd)
    print("bench_vtk: VTK %s vtkFixedPointVolumeRayCastMapper, 2 threads, vs splatd WORKERS 2; "
          "%dx%d, shading on, median of %d frames (rotating views, the two renderers in turn)" %
          (vtk.vtkVersion.GetVTKVersion(), IMG, IMG, frames))
    print("  vtk_ms: the mapper's own time (GetTimeToDraw); vtk_wall: renWin.Render();\n"
          "  splatd_ms: render_ms of its RENDER replies; splatd_rtt: the RENDER round trip\n"
          "  (encode, transfer, zlib decode in python); *_cpu: mean CPU ms per frame of the\n"
          "  whole process (splatd's includes encoding); ratio = vtk_ms / splatd_ms.")
    print("%-9s %8s %8s %8s %8s %10s %10s %10s %7s %s" %
          ("volume", "nonempty", "vtk_ms", "vtk_wall", "vtk_cpu", "splatd_ms", "splatd_rtt",
           "splatd_cpu", "ratio", "10x target"), flush=True)
    rows = []
    tmp = tempfile.mkdtemp(prefix="bench-vtk-data-")
    xvfb = Xvfb()
    server = None
    try:
        try:
            xvfb.__enter__()
        except RuntimeError as e:
            skipped(str(e))
        why = probe_vtk_render()
        if why:
            skipped("VTK cannot render here: " + why)
        if have_splatd:
            server = Server(binary=a.splatd, data_root=tmp, out_dir=a.out,
                            args=["--threads", "2", "--log-level", "warn"]).start()
        for name, vol in volumes(a.only):
            vsaves = saves if name == "neghip" else ()
            nonempty = 100.0 * float((vol > vol.min()).mean())
            try:
                r = bench_volume(name, vol, frames, server, a.out, vsaves)
            except (RuntimeError, TypeError, AttributeError) as e:  # VTK could not render here
                skipped("VTK could not render %s: %s" % (name, e))
            ratio = r["vtk_ms"] / r["splatd_ms"] if r["splatd_ms"] > 0 else float("nan")
            print("%-9s %7.1f%% %8.2f %8.2f %8.2f %10.2f %10.2f %10.2f %7.1f %s" %
                  (name, nonempty, r["vtk_ms"], r["vtk_wall_ms"], r["vtk_cpu_ms"], r["splatd_ms"],
                   r["splatd_rtt_ms"], r["splatd_cpu_ms"], ratio,
                   "met" if ratio >= TARGET else "NOT met"), flush=True)
            print("          best frame: vtk %.2f ms, splatd %.2f ms, ratio %.1f "
                  "(less sensitive to other load on the machine)" %
                  (r["vtk_best_ms"], r["splatd_best_ms"], r["vtk_best_ms"] / r["splatd_best_ms"]),
                  flush=True)
            rows.append((name, r["vtk_ms"], r["splatd_ms"], ratio))
            del vol
    finally:
        if server:
            rc = server.stop()
            if rc != 0:
                print("bench_vtk: splatd exited %d:\n%s" % (rc, server.log()[-2000:]))
            shutil.rmtree(server.tmp, ignore_errors=True)
        xvfb.__exit__(None, None, None)
        shutil.rmtree(tmp, ignore_errors=True)
    for name, vtk_ms, sp_ms, ratio in rows:
        print("vtk_vs_splatd %s vtk_ms %.2f splatd_ms %.2f ratio %.1f" % (name, vtk_ms, sp_ms, ratio))
    if have_splatd and any(r[0] == "neghip" for r in rows):
        for az, el in saves:
            v = os.path.join(a.out, "neghip_vtk_az%g_el%g.png" % (az, el))
            s = os.path.join(a.out, "neghip_splatd_az%g_el%g.png" % (az, el))
            if os.path.exists(v) and os.path.exists(s):
                print("neghip VIEW %g %g: %s and %s, PSNR between them %.1f dB" %
                      (az, el, v, s, psnr_png(v, s)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
