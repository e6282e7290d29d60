"""Look at every Rerun recording the product writes as a person would: in the real viewer.

``python -m scenarios.look`` (``make look``) writes each kind of recording of ``KINDS`` with its own
command into OUT (default ``out/look/KIND.rrd``), opens it in this environment's ``rerun`` viewer
and saves what the viewer shows as ``OUT/KIND.png``, with the time cursor paused at the first
assessment where a P_col series of the event shown raises an alarm (``alarm_time``: P_col >= 20 %;
the largest P_col where none does).

The viewer runs headless: no window and no virtual screen, it draws offscreen through the
machine's Vulkan driver. A Linux machine without a GPU needs Mesa's software driver
(``sudo apt-get install mesa-vulkan-drivers`` on Debian and Ubuntu). Where no Vulkan driver is
found or the viewer does not start, each screenshot is skipped with one line that says why; the
recordings are still written. The viewer keeps its settings and layouts in a throwaway folder,
so that the screenshot shows the recording's own blueprint and the user's viewer is left as it is.

A new kind of recording is one entry of ``KINDS``: its name and the command line that writes it
(``--rerun PATH`` and ``--device`` are added).
"""
import argparse
import glob
import io
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

from scenarios.alarm import alarms
from warpfrs.outputs import atomic_write

STARTUP = 60.0   # s the viewer gets to answer
LOADING = 60.0   # s a recording gets to load
SETTLE = 60.0    # s the picture gets to stop changing


@dataclass(frozen=True)
class Kind:
    """One kind of recording: ``argv`` the ``warpfrs`` command line that writes it, less --rerun."""

    name: str
    argv: tuple


# Each kind at the command's defaults, but small where the defaults take long on a CPU: the sweep's
# slowest and fastest ego (two events, two tabs, one colour range), assess's one approach the road
# view draws on the ego whose neighbour raises the test files' largest predicted P_col (docs/rerun.md),
# guard's first episode in which the predicted guardian at 20 % intervenes.
KINDS = (Kind("cutin", ("cutin",)),
         Kind("rearend", ("rearend",)),
         Kind("sweep", ("sweep", "--no-twins", "--v-egos", "25,35", "--v-diffs", "4")),
         Kind("assess", ("assess", "--recording", "data/ngsim-us101/test", "--ego", "20:29", "--approaches",
                         "predicted")),
         Kind("guard", ("guard", "--episodes", "2", "--clean", "1", "--systems", "predicted",
                        "--thresholds", "predicted=0.2", "--rerun-episode", "cutin-0001")))


def alarm_time(path: str):
    """The first assessment time (s) at which a P_col series of the recording ``path``'s first
    event (the first tab; the first one recorded) raises an alarm (``scenarios.alarm``), else the
    time of its largest P_col; None without P_col."""
    import rerun as rr

    first, top, shown = None, None, None
    for chunk in rr.chunk.RrdReader(path).stream().to_chunks():
        name = chunk.entity_path
        if chunk.is_static or "/p_col/" not in name or name.endswith("/threshold"):
            continue
        shown = shown or name.split("/")[1]
        if name.split("/")[1] != shown:
            continue
        batch = chunk.to_record_batch().to_pydict()
        for stamp, values in zip(batch.get("t", ()), batch.get("Scalars:scalars", ())):
            t = stamp.total_seconds() if hasattr(stamp, "total_seconds") else stamp * 1e-9
            for v in values or ():
                if alarms(v) and (first is None or t < first):
                    first = t
                if top is None or v > top[0]:
                    top = (v, t)
    return first if first is not None else (None if top is None else top[1])


def vulkan_missing():
    """Why the viewer cannot draw here (no Vulkan driver on Linux), else None."""
    if not sys.platform.startswith("linux") or os.environ.get("VK_ICD_FILENAMES"):
        return None
    folders = ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d")
    if not any(glob.glob(os.path.join(f, "*.json")) for f in folders):
        return "no Vulkan driver found (on Debian/Ubuntu: sudo apt-get install mesa-vulkan-drivers)"
    return None


def free_port() -> int:
    """A TCP port free on this machine now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class HeadlessViewer:
    """This environment's ``rerun`` viewer, headless, in a throwaway home; a context manager."""

    def __init__(self, size: str):
        self.size, self.process, self.home = size, None, None

    def __enter__(self):
        try:
            return self.start()
        except BaseException:
            self.__exit__(None, None, None)
            raise

    def start(self):
        import rerun as rr

        if not hasattr(rr, "Viewer"):
            raise RuntimeError(f"rerun-sdk {rr.__version__} has no headless viewer control (rerun.Viewer): "
                               f"pip install -U 'rerun-sdk>=0.47'")
        binary = os.path.join(os.path.dirname(sys.executable), "rerun")
        if not os.path.exists(binary):
            binary = shutil.which("rerun")
        if binary is None:
            raise RuntimeError("no `rerun` viewer next to this Python or on PATH (pip install rerun-sdk)")
        self.home = tempfile.mkdtemp(prefix="warpfrs-look-")
        env = dict(os.environ, HOME=self.home, XDG_CONFIG_HOME=self.home, XDG_DATA_HOME=self.home,
                   XDG_CACHE_HOME=self.home, XDG_RUNTIME_DIR=self.home)
        if sys.platform.startswith("linux"):
            env.setdefault("WGPU_BACKEND", "vulkan")
        port = free_port()
        self.log = open(os.path.join(self.home, "viewer.log"), "w")
        self.process = subprocess.Popen([binary, "--headless", "--hide-welcome-screen", "--port", str(port),
                                         "--window-size", self.size], env=env, stdout=self.log,
                                        stderr=subprocess.STDOUT)
        self.viewer = self.wait(lambda: rr.Viewer.connect(f"rerun+http://127.0.0.1:{port}/relay"), STARTUP, "start")
        self.wait(lambda: self.viewer.get_state(), STARTUP, "answer")
        self.viewer.set_settings({"show_notification_toasts": False})
        return self

    def wait(self, probe, seconds: float, what: str):
        """``probe()``'s value once it returns one without raising, within ``seconds``."""
        end = time.monotonic() + seconds
        while True:
            if self.process.poll() is not None:
                raise RuntimeError(f"the viewer stopped ({self.last_words()})")
            try:
                return probe()
            except Exception:
                if time.monotonic() > end:
                    why = f"the viewer did not {what} within {seconds:.0f} s ({self.last_words()})"
                    raise RuntimeError(why) from None
                time.sleep(0.5)

    def last_words(self) -> str:
        """The viewer log's last error line."""
        self.log.flush()
        with open(self.log.name) as fh:
            lines = [line.strip() for line in fh if "rror" in line or "panic" in line]
        return lines[-1][-200:] if lines else "no error in its log"

    def screenshot(self, rrd: str, at) -> tuple:
        """The viewer's picture of the recording ``rrd``, paused at time ``at`` (s) of timeline t, and
        whether it settled: the viewer keeps drawing what it ingests after it stops loading (on a
        software renderer, seconds later), so pictures are taken until two in a row are the same."""
        if self.viewer.get_state().recordings:
            self.viewer.close("all")
        self.viewer.open(os.path.abspath(rrd))

        def loaded():
            if self.viewer.get_state().loading:
                raise RuntimeError("loading")
        self.wait(loaded, LOADING, "load the recording")
        if at is not None:
            self.viewer.set_time("t", duration=float(at), play_state="paused")
        last, end = b"", time.monotonic() + SETTLE
        while time.monotonic() < end:
            time.sleep(1.0)
            try:
                png = self.viewer.take_screenshot() or b""
            except OSError:         # ConnectionError, TimeoutError: a busy viewer may drop a request
                png = b""
            if png and png == last:
                return png, True
            last = png or last
        if not last:
            raise RuntimeError(f"the viewer returned no picture ({self.last_words()})")
        return last, False

    def __exit__(self, *exc):
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if self.process is not None:
            self.log.close()
        if self.home is not None:
            shutil.rmtree(self.home, ignore_errors=True)
        return False


def write_recording(kind: Kind, path: str, device: str) -> bool:
    """Run ``kind``'s command to write ``path``; whether it succeeded."""
    if os.path.exists(path):
        os.remove(path)
    argv = [sys.executable, "-m", "warpfrs.cli", *kind.argv, "--device", device, "--rerun", path]
    print(f"look: {kind.name}: {' '.join(argv[2:])}", flush=True)
    code = subprocess.run(argv).returncode
    if code != 0:
        print(f"look: {kind.name}: the command failed (exit status {code}); no {path}", flush=True)
    return code == 0


def shrink(png: bytes, width: int) -> bytes:
    """The picture ``png`` scaled to ``width`` pixels wide and reduced to 256 colours (an octree
    palette, no dithering: the heatmaps' colours and the text stay as drawn)."""
    from PIL import Image

    picture = Image.open(io.BytesIO(png)).convert("RGB")
    height = round(picture.height * width / picture.width)
    small = picture.resize((width, height), Image.LANCZOS).quantize(256, method=Image.Quantize.FASTOCTREE,
                                                                    dither=Image.Dither.NONE)
    out = io.BytesIO()
    small.save(out, format="PNG", optimize=True)
    return out.getvalue()


def parse(argv=None):
    """The command line; exit status 2 naming the option for an unknown kind."""
    p = argparse.ArgumentParser(prog="python -m scenarios.look", description=__doc__.split("\n\n")[0])
    p.add_argument("--kinds", default=",".join(k.name for k in KINDS),
                   help=f"comma-separated kinds of recording (default all: {','.join(k.name for k in KINDS)})")
    p.add_argument("--out", default="out/look", help="folder for KIND.rrd and KIND.png (default out/look)")
    p.add_argument("--device", default="cpu", help="--device of the commands (default cpu)")
    p.add_argument("--size", default="1600x1000", help="viewer size in points, WxH (default 1600x1000)")
    p.add_argument("--reuse", action="store_true", help="screenshot the recordings already in OUT, writing none")
    p.add_argument("--width", type=int, help="reduce each screenshot to WIDTH pixels wide in 256 colours (docs/ "
                                             "keeps them so; default: as the viewer draws it)")
    args = p.parse_args(argv)
    names = {k.name: k for k in KINDS}
    unknown = [n for n in args.kinds.split(",") if n not in names]
    if unknown:
        p.error(f"--kinds: unknown {', '.join(unknown)} (known: {', '.join(names)})")
    args.kinds = [names[n] for n in args.kinds.split(",")]
    if args.width is not None and args.width < 16:
        p.error(f"--width: expected at least 16 pixels, got {args.width}")
    return args


def main(argv=None) -> int:
    """Write the recordings, then their screenshots; exit status 1 when a recording was not written."""
    args = parse(argv)
    os.makedirs(args.out, exist_ok=True)
    paths, failed = {}, []
    for kind in args.kinds:
        path = os.path.join(args.out, f"{kind.name}.rrd")
        if args.reuse and not os.path.exists(path):
            print(f"look: {kind.name}: no {path} to reuse")
            failed.append(kind.name)
        elif args.reuse or write_recording(kind, path, args.device):
            paths[kind.name] = path
        else:
            failed.append(kind.name)
    why = vulkan_missing()
    if not paths:
        return 1
    if why:
        print(f"look: screenshots skipped: {why}")
        return 1 if failed else 0
    try:
        with HeadlessViewer(args.size) as viewer:
            for name, path in paths.items():
                at = alarm_time(path)
                png = os.path.join(args.out, f"{name}.png")
                picture, settled = viewer.screenshot(path, at)
                picture = picture if args.width is None else shrink(picture, args.width)
                with atomic_write(png) as fh:
                    fh.write(picture)
                when = "" if at is None else f" at t = {at:.2f} s"
                still = "" if settled else f"; it still changed after {SETTLE:.0f} s, the last picture kept"
                print(f"look: wrote {png} (the viewer{when}{still})")
    except RuntimeError as exc:
        print(f"look: screenshots skipped: {exc}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
