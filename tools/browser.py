"""The lab in a real browser: JupyterLab on 127.0.0.1, Debian's Chromium driven by Playwright.

What a student gets is measured here, not in-process: a private JupyterLab server (token
auth on, default settings except the news pop-up), a headless Chromium at 1280 x 800 (a
laptop) with the file browser open, and helpers that open a notebook, Run All, wait for the
kernel to stay idle, look at what the page shows (errors, widgets, canvases, widths) and
drag on an ipympl canvas while timing what the page shows.

Used by ``tests/browser/`` and by ``bash run.sh bench`` (the ``browser_*`` figures). Needs the
``playwright`` package and ``/usr/bin/chromium`` (``apt-get install chromium``); Playwright's
own browser download is never used (:data:`CHROMIUM` is passed as ``executable_path``).
Nothing in the core imports this module.

Every wait is on a condition with a deadline (:func:`wait_for`); a deadline passed is an
error that says what did not happen.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import os
import re
from pathlib import Path
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

__all__ = [
    "CHROMIUM", "CHROMIUM_FLAGS", "VIEWPORT", "available", "wait_for", "LabServer", "Browser",
    "NotebookPage", "DragTiming", "ExplorerRun", "drive_explorer", "drive_player",
]

#: Debian's Chromium (``apt-get install chromium``).
CHROMIUM = "/usr/bin/chromium"
#: Flags for a headless Chromium in a sandbox-less container with no network but the server.
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync"]
#: The window a student might have: a 1280 x 800 laptop, with the file browser open
#: (JupyterLab's output area is then 848 px wide).
VIEWPORT = {"width": 1280, "height": 800}
#: ipympl's canvases: the first shows the image, the second (on top) takes the mouse.
CANVAS = ".jupyter-matplotlib-canvas-div canvas"
FIGURE = ".jupyter-matplotlib-figure"
INDICATOR = ".jp-NotebookPanel:not(.lm-mod-hidden) .jp-Notebook-ExecutionIndicator"
#: The notebook on show (other tabs are hidden).
NOTEBOOK = ".jp-NotebookPanel:not(.lm-mod-hidden) .jp-Notebook"


def available() -> str | None:
    """None when the browser tests can run here, else why not (one line)."""
    if not Path(CHROMIUM).exists():
        return f"no {CHROMIUM} (apt-get install chromium)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright package is not installed"
    return None


def wait_for(condition, timeout: float, what: str, interval: float = 0.05):
    """Call ``condition()`` until it returns something true; return that.

    Parameters
    ----------
    condition : callable
        No arguments; polled every ``interval`` seconds.
    timeout : float
        Seconds before giving up.
    what : str
        What is awaited, for the error message.

    Raises
    ------
    TimeoutError
        ``timeout`` seconds passed; the message says ``what`` did not happen.
    """
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f"{what}: not within {timeout:g} s")
        time.sleep(interval)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Server:
    """A private server (JupyterLab or Voila) serving a copy of ``notebooks/`` (JupyterLab:
    the student lab staged from it, :class:`LabServer`) on 127.0.0.1 with a token, stopped
    by its own process id (:meth:`stop`).

    The copy lives in a temporary folder, so autosave or a saved scene never touches the
    repository. Settings, workspaces and configuration are private and default.

    Parameters
    ----------
    notebooks : path-like
        The folder to serve (copied).
    log : path-like, optional
        Where the server's output goes (default: in the temporary folder).
    """

    #: A path the server answers without starting a kernel, polled until it does.
    _PROBE = "/"

    def __init__(self, notebooks, log=None):
        self.root = Path(tempfile.mkdtemp(prefix="lmcore-lab-"))
        self._stage(Path(notebooks))
        self.token = secrets.token_hex(16)
        self.port = _free_port()
        self.log_path = Path(log) if log else self.root / "server.log"
        self.process: subprocess.Popen | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def _environment(self) -> dict:
        settings = self.root / "settings"
        folder = settings / "@jupyterlab" / "apputils-extension"
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "notification.jupyterlab-settings").write_text(
            json.dumps({"fetchNews": "false", "checkForUpdates": False}))
        env = dict(os.environ, JUPYTERLAB_SETTINGS_DIR=str(settings),
                   JUPYTERLAB_WORKSPACES_DIR=str(self.root / "workspaces"),
                   JUPYTER_CONFIG_DIR=str(self.root / "config"),
                   JUPYTER_RUNTIME_DIR=str(self.root / "runtime"))
        env.pop("JUPYTER_TOKEN", None)
        # the kernels import tools.browser (drive_explorer asks them for the explorer's
        # state): the repository's root, where tools/ lives, goes on their path
        root = str(Path(__file__).resolve().parents[1])
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        return env

    def _stage(self, notebooks: Path) -> None:
        shutil.copytree(notebooks, self.root / "notebooks")

    def _args(self) -> list[str]:
        raise NotImplementedError  # each server says how it is started

    def _answers(self) -> bool:
        try:
            with urllib.request.urlopen(f"{self.url}{self._PROBE}", timeout=2) as r:
                return r.status == 200
        except urllib.error.HTTPError:
            return True  # it answered (e.g. 404): it is up
        except OSError:
            return False

    def start(self, timeout: float = 60.0):
        """Start the server and wait until it answers."""
        self._log = open(self.log_path, "w")
        self.process = subprocess.Popen(self._args(), env=self._environment(), cwd=self.root,
                                        stdout=self._log, stderr=subprocess.STDOUT,
                                        start_new_session=True)

        def answers():
            if self.process.poll() is not None:
                raise RuntimeError(f"{Path(self._args()[0]).name} exited "
                                   f"({self.process.returncode}); see {self.log_path}")
            return self._answers()
        wait_for(answers, timeout, f"{type(self).__name__} answering", interval=0.2)
        return self

    def stop(self, timeout: float = 20.0) -> None:
        """Stop the server by its process id (it shuts its kernels down first)."""
        if self.process is None:
            return
        if self.process.poll() is None:
            os.kill(self.process.pid, signal.SIGTERM)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                os.kill(self.process.pid, signal.SIGKILL)
                self.process.wait(5)
        self._log.close()
        self.process = None
        shutil.rmtree(self.root, ignore_errors=True)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


class LabServer(_Server):
    """A private JupyterLab serving the student lab on 127.0.0.1 with a token.

    Its root holds what ``bash run.sh lab`` serves a student, staged by the same code
    (:func:`tools.lab.stage_lab`, from the repository holding ``notebooks``): the notebooks,
    ``apps/``, ``exercises/student/``, ``docs/*.md`` and ``data/``, so the notebooks' links
    to ``../docs/method.md`` and the files they name resolve as they do for a student.
    Default settings except the news and update checks (their pop-up would cover the page).

    Parameters
    ----------
    notebooks : path-like
        The repository's ``notebooks/`` folder; the lab is staged from its parent.
    log : path-like, optional
        Where the server's output goes (default: in the temporary folder).
    """

    def __init__(self, notebooks, log=None):
        super().__init__(notebooks, log)
        self._PROBE = f"/api/status?token={self.token}"

    def _stage(self, notebooks: Path) -> None:
        from .lab import stage_lab

        stage_lab(self.root, repo=notebooks.resolve().parent)

    def _args(self) -> list[str]:
        jupyter = Path(sys.executable).with_name("jupyter")
        args = [str(jupyter), "lab", "--no-browser", "--ServerApp.ip=127.0.0.1",
                f"--ServerApp.port={self.port}", "--ServerApp.port_retries=0",
                f"--IdentityProvider.token={self.token}", f"--ServerApp.root_dir={self.root}",
                # window.jupyterapp: the notebook's model, whatever cells the view renders
                "--LabApp.expose_app_in_browser=True"]
        if os.geteuid() == 0:
            args.append("--allow-root")
        return args


class VoilaServer(_Server):
    """Voila serving one notebook of a copy of ``notebooks/`` as a page of its own (the
    code hidden), on 127.0.0.1 with a token. Opening :attr:`page_url` runs the notebook
    in a fresh kernel.

    Parameters
    ----------
    notebooks : path-like
        The folder to copy.
    notebook : str
        The notebook to serve, relative to ``notebooks``, e.g. ``"apps/explorer.ipynb"``.
    log : path-like, optional
    """

    _PROBE = "/voila/static/"  # answered (404) without running the notebook

    def __init__(self, notebooks, notebook: str, log=None):
        super().__init__(notebooks, log)
        self.notebook = notebook

    @property
    def page_url(self) -> str:
        return f"{self.url}/?token={self.token}"

    def _args(self) -> list[str]:
        voila = Path(sys.executable).with_name("voila")
        return [str(voila), str(self.root / "notebooks" / self.notebook), "--no-browser",
                "--Voila.ip=127.0.0.1", f"--Voila.port={self.port}", "--Voila.port_retries=0",
                f"--token={self.token}"]


class Browser:
    """Headless Chromium (Debian's) with a fresh profile, at :data:`VIEWPORT`."""

    def __init__(self):
        from playwright.sync_api import sync_playwright

        self.profile = tempfile.mkdtemp(prefix="lmcore-chromium-")
        self._pw = sync_playwright().start()
        self.context = self._pw.chromium.launch_persistent_context(
            self.profile, executable_path=CHROMIUM, headless=True, args=CHROMIUM_FLAGS,
            viewport=VIEWPORT)

    def close(self) -> None:
        self.context.close()
        self._pw.stop()
        shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


#: In-page instruments: kernel-channel traffic, the canvas' pixel changes, the readout's.
_INSTRUMENTS = """
() => {
  if (window.__lm) return;
  const lm = window.__lm = {sent: [], received: [], ups: [], keys: []};
  const Native = window.WebSocket;
  window.WebSocket = function (...args) {
    const ws = new Native(...args);
    const send = ws.send.bind(ws);
    ws.send = (data) => { lm.sent.push([performance.now(), typeof data === 'string' ? data.length : (data.byteLength || data.size || 0), kind(data)]); send(data); };
    ws.addEventListener('message', (e) => lm.received.push([performance.now(), kind(e.data)]));
    return ws;
  };
  window.WebSocket.prototype = Native.prototype;
  Object.assign(window.WebSocket, {OPEN: 1, CLOSED: 3, CONNECTING: 0, CLOSING: 2});
  const decoder = new TextDecoder();
  function kind(data) {
    let text = '';
    if (typeof data === 'string') text = data;
    else if (data instanceof ArrayBuffer) text = decoder.decode(new Uint8Array(data, 0, Math.min(data.byteLength, 4000)));
    else return 'blob';
    text = text.replace(/\\+"/g, '"');
    const msg = text.match(/"msg_type": ?"([a-z_]+)"/);
    const state = text.match(/"execution_state": ?"([a-z_]+)"/);
    if (msg && msg[1] === 'status' && state) return 'status:' + state[1];
    const m = text.match(/"type": ?"([a-z_]+)"/g);
    return (msg ? msg[1] : '') + (m ? ':' + m.map((s) => s.split('"')[3]).join(',') : '');
  }
  window.addEventListener('mouseup', () => lm.ups.push(performance.now()), true);
  window.addEventListener('keydown', () => lm.keys.push(performance.now()), true);
}
"""


@dataclass
class DragTiming:
    """One drag as the page saw it (milliseconds from the mouse's release or a key press).

    Attributes
    ----------
    readout_ms : float
        Until the watched text (the readout) changed.
    canvas_ms : float
        Until the last change of the canvas' pixels (the picture settled).
    readout : str
        The text after the change.
    """

    readout_ms: float
    canvas_ms: float
    readout: str = ""
    frames: list = field(default_factory=list)


class Page:
    """A page in the browser with the in-page instruments installed: the kernel channel's
    traffic, mouse releases and key presses, and a watch on one figure's canvas and one
    element's text (:meth:`start_watch`). :class:`NotebookPage` (JupyterLab) and
    :class:`AppPage` (Voila) open one.

    Attributes
    ----------
    page : playwright.sync_api.Page
    """

    page = None

    def traffic(self, since_ms: float = 0.0) -> dict:
        """Kernel-channel messages since ``since_ms`` (page clock): counts by type."""
        sent, received = self.page.evaluate(
            "(t) => [__lm.sent.filter(m => m[0] >= t).map(m => m[2]),"
            " __lm.received.filter(m => m[0] >= t).map(m => m[1])]", since_ms)
        out: dict = {}
        for direction, kinds in (("sent", sent), ("received", received)):
            for k in kinds:
                key = f"{direction}:{k or 'binary'}"
                out[key] = out.get(key, 0) + 1
        return out

    def seconds_to_rest(self, since_ms: float, hold_s: float = 1.0, timeout: float = 10.0) -> float:
        """Seconds from ``since_ms`` (page clock) until the kernel's last "idle" status
        message, once no status message has come for ``hold_s`` (it stayed idle).

        Raises
        ------
        TimeoutError
            The kernel did not stay idle for ``hold_s`` within ``timeout``.
        """
        def rested():
            events = self.page.evaluate(
                "(t) => __lm.received.filter(m => m[0] >= t && m[1].startsWith('status:'))",
                since_ms)
            now = self.now()
            if not events:
                return [since_ms] if now - since_ms >= hold_s * 1000 else None
            t_last, kind = events[-1]
            if kind == "status:idle" and now - t_last >= hold_s * 1000:
                return [t_last]
            return None
        (t_idle,) = wait_for(rested, timeout + hold_s, f"the kernel idle for {hold_s:g} s")
        return max(0.0, (t_idle - since_ms) / 1000)

    def now(self) -> float:
        """The page's clock (``performance.now()``, milliseconds)."""
        return self.page.evaluate("() => performance.now()")

    def settle(self, quiet_s: float = 1.0, timeout: float = 6.0) -> float:
        """Wait until no draw is requested for ``quiet_s`` (the last canvases of a Run All
        may still be rendering and ask for their first draw); return the seconds waited.

        Raises
        ------
        TimeoutError
            Draws were still requested after ``timeout`` seconds (a redraw loop), with
            their count.
        """
        t0 = self.now()

        def calm():
            sent = self.page.evaluate(
                "(t) => __lm.sent.filter(m => m[0] >= t && m[2] === 'comm_msg:draw')"
                ".map(m => m[0])", t0)
            return self.now() - (sent[-1] if sent else t0) >= quiet_s * 1000
        try:
            wait_for(calm, timeout, "no draw requested")
        except TimeoutError:
            n = self.traffic(t0).get("sent:comm_msg:draw", 0)
            raise TimeoutError(f"the page kept asking for draws: {n} in {timeout:g} s "
                               "(a redraw loop)") from None
        return (self.now() - t0) / 1000

    def quiet(self, seconds: float = 2.0) -> dict:
        """Kernel traffic over ``seconds`` of doing nothing (a resting lab sends none)."""
        t0 = self.now()
        time.sleep(seconds)  # the observation window itself, not a wait for something
        return self.traffic(t0)

    # -- interacting -----------------------------------------------------------------------
    def canvas_box(self, index: int = 0) -> dict:
        """The bounding box of figure ``index``'s mouse canvas (page pixels)."""
        canvas = self.page.locator(FIGURE).nth(index).locator(
            ".jupyter-matplotlib-canvas-div canvas").nth(1)
        canvas.scroll_into_view_if_needed()
        return canvas.bounding_box()

    def start_watch(self, figure: int, text_selector: str) -> None:
        """Start recording, in the page, every change of figure ``figure``'s pixels and of
        the text of ``text_selector`` (timestamps on the page's clock)."""
        self.page.evaluate(_WATCH, [figure, text_selector])

    def watch(self) -> dict:
        """The recorded changes: ``{"frames": [t, ...], "texts": [[t, text], ...]}``."""
        return self.page.evaluate("() => ({frames: __lm.watch.frames, texts: __lm.watch.texts})")

    def timed(self, action, settle_ms: float = 400.0, timeout: float = 20.0,
              key: bool = False) -> DragTiming:
        """Do ``action()`` (a drag ending in a mouse release, or a key press) and time the
        page's answer: the watched text changing, and the canvas' last change before it
        stayed still for ``settle_ms``.

        Raises
        ------
        TimeoutError
            The text did not change, or the canvas did not settle, within ``timeout``.
        """
        before = self.watch()
        n_text = len(before["texts"])
        action()
        t_event = self.page.evaluate("() => __lm.keys.at(-1)" if key else "() => __lm.ups.at(-1)")

        def answered():
            w = self.watch()
            texts = [t for t in w["texts"][n_text:] if t[0] >= t_event]
            if not texts:
                return None
            frames = [f for f in w["frames"] if f >= t_event]
            if frames and self.now() - max(frames[-1], texts[0][0]) >= settle_ms:
                return texts, frames
            if not frames and self.now() - texts[0][0] >= 3 * settle_ms:
                return texts, frames
            return None

        texts, frames = wait_for(answered, timeout, "the readout changing and the canvas "
                                 "settling after the interaction")
        readout_ms = texts[0][0] - t_event
        canvas_ms = (frames[-1] - t_event) if frames else float("nan")
        return DragTiming(readout_ms, canvas_ms, texts[-1][1], [f - t_event for f in frames])

    def drag(self, box: dict, start: tuple[float, float], end: tuple[float, float],
             moves: int = 8, spacing_s: float = 0.05) -> None:
        """Press at ``start``, move in ``moves`` steps ``spacing_s`` apart (ipympl throttles
        motion events), release at ``end``; points are fractions of ``box``."""
        mouse = self.page.mouse
        x0, y0 = box["x"] + start[0] * box["width"], box["y"] + start[1] * box["height"]
        x1, y1 = box["x"] + end[0] * box["width"], box["y"] + end[1] * box["height"]
        mouse.move(x0, y0)
        mouse.down()
        for i in range(1, moves + 1):
            time.sleep(spacing_s)  # pacing the gesture, as a hand does (ipympl drops faster)
            mouse.move(x0 + (x1 - x0) * i / moves, y0 + (y1 - y0) * i / moves)
        time.sleep(spacing_s)
        mouse.up()



class NotebookPage(Page):
    """One notebook open in JupyterLab, with the in-page instruments installed.

    Parameters
    ----------
    browser : Browser
    server : LabServer
    path : str
        The notebook's path below the served folder, e.g. ``"notebooks/06-explorer.ipynb"``.
    """

    _opened = 0  # pages opened so far (each gets a workspace of its own)

    def __init__(self, browser: Browser, server: LabServer, path: str):
        self._server = server
        self.page = browser.context.new_page()
        self.page.add_init_script(f"({_INSTRUMENTS})()")
        # Open JupyterLab, wait until it knows the kernels, then open the notebook: opened
        # from the URL at once, JupyterLab sometimes asks which kernel to start (it had not
        # loaded the list yet) and then starts none.
        # a workspace of its own, reset: no tab of an earlier page restored beside it
        NotebookPage._opened += 1
        self.page.goto(f"{server.url}/lab/workspaces/lmcore-{NotebookPage._opened}"
                       f"?reset&token={server.token}")
        self.page.wait_for_function(
            "() => window.jupyterapp && window.jupyterapp.serviceManager.kernelspecs.specs"
            " && window.jupyterapp.serviceManager.kernelspecs.specs.kernelspecs.python3",
            timeout=60_000)
        self.page.wait_for_function("() => window.jupyterapp && window.jupyterapp.commands"
                                    ".hasCommand('docmanager:open')", timeout=60_000)
        self.page.evaluate("async (path) => { await window.jupyterapp.restored;"
                           " window.lmPanel = await window.jupyterapp.commands.execute("
                           "'docmanager:open', {path, factory: 'Notebook'}); }", path)
        self.page.wait_for_selector(f"{NOTEBOOK} .jp-Cell", timeout=60_000)
        self.dialogs: list[str] = []  # the text of every dialog answered
        try:
            self._wait_for_kernel(path)
        except TimeoutError:
            self.page.close()  # the caller may open it again on a new page
            raise
        self._answer_dialogs()
        self._open_file_browser()

    _KERNEL_STATE = """() => { const w = window.lmPanel;
        const s = w && w.sessionContext;
        return {dialog: document.querySelectorAll('.jp-Dialog').length,
                title: w ? w.title.label : null,
                current: window.jupyterapp.shell.currentWidget === w,
                ready: !!(s && s.isReady), pending: !!(s && s.pendingInput),
                kernel: !!(s && s.session && s.session.kernel),
                status: s && s.session && s.session.kernel ? s.session.kernel.status : null,
                name: s ? s.kernelPreference.name || null : null}; }"""

    def _wait_for_kernel(self, path: str, timeout: float = 90.0) -> None:
        """Wait until the notebook's kernel runs and shows idle, answering any dialog
        on the way (JupyterLab may ask which kernel to start before it starts one) and
        asking for the notebook's kernel once if, half-way, none was started.

        Raises
        ------
        TimeoutError
            With what the page showed (dialogs, the session's state), and a screenshot
            written to ``results/browser/`` for the CI log to point at.
        """
        deadline = time.monotonic() + timeout
        asked = False
        state: dict = {}
        while time.monotonic() < deadline:
            state = self.page.evaluate(self._KERNEL_STATE)
            if state["dialog"]:
                self._answer_dialogs()
                continue
            if state["kernel"] and state["status"] == "idle" and self.page.locator(
                    f"{INDICATOR}[data-status='idle']").count():
                return
            if not asked and not state["kernel"] and time.monotonic() > deadline - timeout / 2:
                asked = True  # no kernel after half the time: ask for the notebook's own
                self.page.evaluate("() => window.lmPanel.sessionContext"
                                   ".changeKernel({name: 'python3'})")
            time.sleep(0.1)
        shot = Path("results/browser") / f"open-timeout-{Path(path).stem}.png"
        try:
            shot.parent.mkdir(parents=True, exist_ok=True)
            self.page.screenshot(path=str(shot))
        except Exception:  # noqa: BLE001 - the diagnosis must not hide the timeout
            shot = None
        log = ""
        if self._server.log_path.exists():
            log = "\n".join(self._server.log_path.read_text(errors="replace").splitlines()[-15:])
        raise TimeoutError(f"{path}: no idle kernel within {timeout:g} s; the page showed "
                           f"{state}, dialogs answered {self.dialogs}, screenshot {shot}; "
                           f"the server's log ends:\n{log}")

    def _answer_dialogs(self) -> None:
        """Accept any dialog in the way (JupyterLab sometimes asks to select the kernel the
        notebook names), keeping its text."""
        dialog = self.page.locator(".jp-Dialog")
        for _ in range(5):
            if not dialog.count():
                return
            self.dialogs.append(dialog.first.inner_text())
            select = dialog.first.locator("select")
            if select.count():  # "Select Kernel": the notebook's own, python3
                select.first.select_option(label="Python 3 (ipykernel)")
            dialog.first.locator(".jp-Dialog-button.jp-mod-accept").first.click()
            try:
                dialog.first.wait_for(state="detached", timeout=5_000)
            except Exception:  # noqa: BLE001 - tried again below, then reported
                pass
        raise RuntimeError(f"a dialog would not close: {self.dialogs[-1]!r}")

    def _open_file_browser(self) -> None:
        if not self.page.locator("#filebrowser").is_visible():
            self.page.locator(".jp-SideBar [data-id='filebrowser']").first.click()
            self.page.wait_for_selector("#filebrowser", state="visible", timeout=10_000)

    def close(self) -> None:
        """Shut the notebook's kernel down and close the page."""
        try:
            self.page.evaluate("async () => { const w = window.lmPanel;"
                               " if (w && w.sessionContext) await w.sessionContext.shutdown(); }")
        finally:
            self.page.close()

    # -- running -------------------------------------------------------------------------
    def run_all(self, timeout: float = 180.0) -> None:
        """Run All from the menu, then wait until every cell ran (or Run All stopped at an
        error, as JupyterLab's does), none is queued or running and the kernel shows idle.

        Run All clears each code cell's execution count when it queues the cell: a count
        left from the saved file is never taken for a new one."""
        page = self.page
        started = "c => c.executionCount === null || c.executionState === 'running'"
        for attempt in range(2):  # a first Run All right after opening is sometimes lost
            self._answer_dialogs()
            page.locator(f"{NOTEBOOK} .jp-Cell").first.click()
            page.locator(".lm-MenuBar-item", has_text="Run").first.click()
            page.locator(".lm-Menu-item", has_text="Run All Cells").first.click()
            try:
                wait_for(lambda: True in self._cells(started), 10, "Run All queuing the cells")
                break
            except TimeoutError:
                if attempt:
                    raise

        def finished():
            if self.status() != "idle":
                return False
            states = self._cells("c => [c.executionState, c.executionCount,"
                                 " [...Array(c.outputs.length).keys()].some("
                                 "j => c.outputs.get(j).type === 'error')]")
            if any(state == "running" for state, _, _ in states):
                return False
            return all(count is not None for _, count, _ in states) or any(
                failed for _, _, failed in states)
        wait_for(finished, timeout, "every cell run (none queued or running, kernel idle)",
                 interval=0.2)

    def _cells(self, expression: str) -> list:
        """``expression`` (JavaScript, of a code cell's model) for every code cell."""
        return self.page.evaluate(
            "(f) => { const cells = window.lmPanel.content.model.cells;"
            " const fn = eval(f); const out = [];"
            " for (let i = 0; i < cells.length; i++) { const c = cells.get(i);"
            " if (c.type === 'code') out.push(fn(c)); } return out; }", expression)

    def outputs(self) -> list[dict]:
        """Every output of every code cell (nbformat JSON), with ``"cell"`` its index among
        all cells."""
        return self.page.evaluate(
            "() => { const cells = window.lmPanel.content.model.cells;"
            " const out = []; for (let i = 0; i < cells.length; i++) { const c = cells.get(i);"
            " if (c.type !== 'code') continue;"
            " for (let j = 0; j < c.outputs.length; j++)"
            " out.push(Object.assign({cell: i}, c.outputs.get(j).toJSON())); } return out; }")

    def status(self) -> str:
        """The kernel's state as the notebook's toolbar shows it (idle, busy, ...)."""
        return self.page.get_attribute(INDICATOR, "data-status") or ""

    def idle_fraction(self, seconds: float = 2.0, interval: float = 0.05) -> float:
        """The fraction of samples, over ``seconds``, in which the kernel showed idle."""
        samples = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            samples.append(self.status() == "idle")
            time.sleep(interval)
        return sum(samples) / max(len(samples), 1)

    def execute(self, code: str) -> str:
        """Run ``code`` in the notebook's kernel (not as a cell); return what it printed.

        For a test to ask the kernel where things are (e.g. an obstacle's pixel position);
        raises RuntimeError with the exception's text when the code fails."""
        out = self.page.evaluate(
            "async (code) => { const k = window.lmPanel"
            ".sessionContext.session.kernel; const f = k.requestExecute({code,"
            " store_history: false, silent: false}); let out = '', err = null;"
            " f.onIOPub = (m) => { if (m.header.msg_type === 'stream') out += m.content.text;"
            " if (m.header.msg_type === 'error') err = m.content.ename + ': ' + m.content.evalue; };"
            " await f.done; return [out, err]; }", code)
        if out[1]:
            raise RuntimeError(out[1])
        return out[0]

    # -- what the page shows -------------------------------------------------------------
    def error_outputs(self) -> list[dict]:
        """Every error and stderr output (nbformat JSON, with ``"cell"``)."""
        return [o for o in self.outputs() if o["output_type"] == "error"
                or (o["output_type"] == "stream" and o.get("name") == "stderr")]

    def widget_cells(self) -> list[int]:
        """Indices of the cells with a widget among their outputs."""
        return sorted({o["cell"] for o in self.outputs()
                       if "application/vnd.jupyter.widget-view+json" in o.get("data", {})})

    def show_cell(self, index: int):
        """Scroll cell ``index`` into view (the notebook renders only cells near the view)
        and return a locator of it."""
        self.page.evaluate(
            "async (i) => { const nb = window.lmPanel.content;"
            " await nb.scrollToItem(i, 'auto'); nb.widgets[i].node.setAttribute('data-lm-cell', i); }",
            index)
        return self.page.locator(f"[data-lm-cell='{index}']")

    def widget_errors(self) -> int:
        """How many rendered outputs say "Error displaying widget" (cells scrolled into view
        one by one)."""
        found = 0
        for i in self.widget_cells():
            cell = self.show_cell(i)
            found += cell.locator(".jp-OutputArea-output",
                                  has_text="Error displaying widget").count()
        return found

    def figure_report(self) -> list[dict]:
        """Per ipympl figure: its cell, its canvas' drawn colours (``ink``: 1 for a blank
        canvas, 0 when there is no canvas) and its width beside its output area's."""
        out = []
        for i in self.widget_cells():
            cell = self.show_cell(i)
            figures = cell.locator(FIGURE)
            try:
                wait_for(lambda: figures.count() or cell.locator(".jp-OutputArea-output",
                         has_text="Error displaying widget").count() or None, 15,
                         f"cell {i}'s widget rendered")
            except TimeoutError:
                shows = cell.locator(".jp-OutputArea").first.inner_text()[:200]
                raise TimeoutError(f"cell {i}'s widget never rendered (no ipympl figure within"
                                   f" 15 s); its output shows: {shows!r}") from None
            for k in range(figures.count()):
                fig = figures.nth(k)
                fig.scroll_into_view_if_needed()
                try:
                    ink = wait_for(lambda: (fig.evaluate(_CANVAS_INK) or 0) > 1, 10,
                                   f"cell {i}'s canvas drawn") and fig.evaluate(_CANVAS_INK)
                except TimeoutError:
                    ink = fig.evaluate(_CANVAS_INK) or 0
                out.append({"cell": i, "ink": ink} | fig.evaluate(_FIGURE_GEOMETRY))
        return out

class AppPage(Page):
    """A notebook served by Voila (:class:`VoilaServer`), open and rendered: every ipympl
    canvas drawn, the explorer's readout shown.

    Parameters
    ----------
    browser : Browser
    server : VoilaServer
    timeout : float
        Seconds for Voila to run the notebook and the page to draw its figures.

    Raises
    ------
    TimeoutError
        The page showed no drawn figure within ``timeout``; the message quotes what the
        page showed instead (Voila's error text, "Error displaying widget").
    """

    #: What Voila or ipywidgets show instead of a figure when something failed.
    ERRORS = ("Error displaying widget", "There was an error when executing cell")

    def __init__(self, browser: Browser, server: "VoilaServer", timeout: float = 120.0):
        self.page = browser.context.new_page()
        self.page.add_init_script(f"({_INSTRUMENTS})()")
        t0 = time.monotonic()
        self.page.goto(server.page_url, timeout=timeout * 1000)

        def drawn():
            figures = self.page.locator(FIGURE)
            if any(e in self.text() for e in self.ERRORS):
                return "error"
            return figures.count() and all((figures.nth(k).evaluate(_CANVAS_INK) or 0) > 1
                                           for k in range(figures.count()))
        try:
            found = wait_for(drawn, timeout, "the page's figures drawn", interval=0.2)
        except TimeoutError:
            found = "timeout"
        if found in ("error", "timeout"):
            raise TimeoutError(f"Voila's page showed no drawn figure ({found}); it shows: "
                               f"{self.text()[:400]!r}")
        self.load_s = time.monotonic() - t0

    def text(self) -> str:
        """The page's text as a reader sees it."""
        return self.page.locator("body").inner_text()

    def figure_report(self) -> list[dict]:
        """Per ipympl figure: ``ink`` (distinct colours of its canvas, 1 when blank) and its
        width beside the element holding it (as :meth:`NotebookPage.figure_report`)."""
        figures = self.page.locator(FIGURE)
        return [{"ink": figures.nth(k).evaluate(_CANVAS_INK) or 0}
                | figures.nth(k).evaluate(_FIGURE_GEOMETRY) for k in range(figures.count())]

    def close(self) -> None:
        self.page.close()


_FIGURE_GEOMETRY = """
(fig) => {
  const out = fig.closest('.jp-OutputArea-output') || fig.parentElement;
  const f = fig.getBoundingClientRect(), o = out.getBoundingClientRect();
  const canvas = fig.querySelector('.jupyter-matplotlib-canvas-div canvas');
  return {figure_width: f.width, figure_right: f.right, output_width: o.width,
          output_right: o.right, canvas_width: canvas ? canvas.getBoundingClientRect().width : 0};
}
"""

#: Distinct colours among a grid of samples of the image canvas: 1 for a blank canvas, null
#: while it has no size.
_CANVAS_INK = """
(fig) => {
  const c = fig.querySelector('.jupyter-matplotlib-canvas-div canvas');
  if (!c || !c.width || !c.height) return null;
  const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
  const seen = new Set();
  for (let i = 0; i < d.length; i += 4 * 97) seen.add((d[i] << 24) | (d[i+1] << 16) | (d[i+2] << 8) | d[i+3]);
  return seen.size;
}
"""

#: A hook on the drawImage of one figure's image canvas (each picture ipympl paints, timed
#: at the animation frame that shows it), and a MutationObserver on one element's text.
_WATCH = """
([index, selector]) => {
  const lm = window.__lm;
  if (lm.watch) lm.watch.stop = true;
  const fig = document.querySelectorAll('.jupyter-matplotlib-figure')[index];
  const canvas = fig.querySelector('.jupyter-matplotlib-canvas-div canvas');
  // ipympl paints each image the kernel sends onto this canvas with drawImage (its view's
  // update_canvas): that call, seen at the next animation frame (when the browser paints
  // it), is a change of the picture. Hashing the pixels at every frame instead took a
  // large share of a core on this 2-core machine and slowed the kernel being measured.
  const ctx = canvas.getContext('2d');
  const w = lm.watch = {frames: [], texts: [], stop: false, canvas};
  if (!ctx.__lmDraw) {
    ctx.__lmDraw = ctx.drawImage;
    ctx.drawImage = function (...args) {
      const out = ctx.__lmDraw.apply(this, args);
      const now = window.__lm.watch;
      if (now && now.canvas === this.canvas && !now.stop && !now.scheduled) {
        now.scheduled = true;
        requestAnimationFrame(() => { now.scheduled = false; now.frames.push(performance.now()); });
      }
      return out;
    };
  }
  const el = document.querySelector(selector);
  let text = el.innerText;
  new MutationObserver(() => {
    if (el.innerText !== text) { text = el.innerText; w.texts.push([performance.now(), text]); }
  }).observe(el, {subtree: true, childList: true, characterData: true});
}
"""


#: Kernel-side: where to press for obstacle 0 and the start (fractions of the figure,
#: from its top left), and what the explorer holds; printed as JSON.
def explorer_state(ex) -> dict:
    """Where an Explorer's obstacle 0 and start are on its canvas, and what it holds.

    Run in the notebook's kernel by :func:`drive_explorer` (through
    :meth:`NotebookPage.execute`), and in this process on an Explorer of the same size by
    :func:`drive_app` (Voila gives no way to ask the kernel).

    Parameters
    ----------
    ex : lmcore.labs.widgets.Explorer
        Drawn at least once (its layout is final only then).

    Returns
    -------
    dict
        ``obstacle`` and ``start``: ``[x, y]`` as fractions of the canvas (0 at the left
        and top), the obstacle's point nearest its middle; ``obstacle0`` (its repr),
        ``start_xy`` (m), ``gamma``, ``message`` (the status line) and ``last_error``.
    """
    import numpy as np

    from lmcore.labs.widgets import obstacle_distance

    fig, ax = ex.fig, ex.ax
    w, h = fig.bbox.width, fig.bbox.height

    def frac(p):
        x, y = ax.transData.transform(p)
        return [float(x) / w, float(h - y) / h]
    o = ex.scenario.obstacles[0]
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    m = 0.05 * (x1 - x0)
    inside = [(x, y) for x in np.linspace(x0 + m, x1 - m, 60)
              for y in np.linspace(y0 + m, y1 - m, 60) if obstacle_distance(o, x, y) == 0]
    mid = np.median(np.array(inside), axis=0)
    grab = min(inside, key=lambda p: (p[0] - mid[0]) ** 2 + (p[1] - mid[1]) ** 2)
    return {"obstacle": frac(grab), "start": frac(ex.scenario.start),
            "obstacle0": repr(o), "start_xy": [float(v) for v in ex.scenario.start],
            "gamma": float(ex.sliders["gamma"].value), "message": ex.message,
            "last_error": repr(ex.last_error)}


#: What the kernel runs once before :func:`drive_explorer` asks it for the state.
_EXPLORER_STATE = ("import json as _json\n"
                   "from tools.browser import explorer_state as _lmcore_state\n")


@dataclass
class ExplorerRun:
    """What :func:`drive_explorer` measured.

    Attributes
    ----------
    drags : list of DragTiming
        Release of the mouse to the readout and to the canvas settling, per drag.
    kinds : list of str
        ``"obstacle"`` or ``"start"``, per drag.
    moved : list of bool
        Whether the explorer's scene changed as dragged, per drag (asked of the kernel).
    gamma : list of DragTiming
        Key press to the readout changing, per key press on the gamma slider.
    gamma_values : list of float
        The slider's value after each key press (asked of the kernel).
    """

    drags: list = field(default_factory=list)
    kinds: list = field(default_factory=list)
    moved: list = field(default_factory=list)
    gamma: list = field(default_factory=list)
    gamma_values: list = field(default_factory=list)

    def canvas_ms(self) -> list[float]:
        """Release to the canvas settling, per drag (ms)."""
        return [d.canvas_ms for d in self.drags]

    def figures(self) -> dict:
        """The bench's figures: median, p95 and trend of the drags (the median of the last
        five over that of the first five, and their difference in ms); gamma's median."""
        import numpy as np

        ms = np.array(self.canvas_ms())
        first, last = np.median(ms[:5]), np.median(ms[-5:])
        return {"browser_drag_ms_median": float(np.median(ms)),
                "browser_drag_ms_p95": float(np.percentile(ms, 95)),
                "browser_drag_trend": float(last / first),
                "browser_drag_growth_ms": float(last - first),
                "browser_gamma_ms": float(np.median([g.readout_ms for g in self.gamma]))}


def _gestures(page: Page, box: dict, run: "ExplorerRun", drags: int, keys: int, before,
              after, message, obstacle_step=(0.06, 0.0)) -> "ExplorerRun":
    """Drag obstacle 0 and the start in turn, there and back, then press the right arrow on
    the gamma slider ``keys`` times; each timed (:meth:`Page.timed`) into ``run``.

    ``before(i)`` gives drag ``i``'s targets (:func:`explorer_state`'s ``obstacle`` and
    ``start``); ``after(i, kind, state)`` whether the scene changed as dragged (None when it
    cannot be asked); ``message()`` the status line for an error message. The obstacle
    moves by ``obstacle_step`` (fractions of the canvas, x right and y down), the start by
    5 % of the canvas' height."""
    for i in range(drags):
        state = before(i)
        back = (i // 2) % 2 == 1
        if i % 2 == 0:
            kind, a = "obstacle", state["obstacle"]
            sign = -1 if back else 1
            b = (a[0] + sign * obstacle_step[0], a[1] + sign * obstacle_step[1])
        else:
            kind, a = "start", state["start"]
            b = (a[0], a[1] + (0.05 if back else -0.05))
        try:
            run.drags.append(page.timed(lambda: page.drag(box, tuple(a), b)))
        except TimeoutError as exc:
            raise TimeoutError(f"drag {i} (the {kind}): {exc}; the explorer's status line: "
                               f"{message()!r}") from None
        run.kinds.append(kind)
        run.moved.append(after(i, kind, state))
    handle = page.page.locator(".widget-slider", has_text="gamma").locator(".noUi-handle").first
    handle.scroll_into_view_if_needed()
    handle.focus()
    for _ in range(keys):
        answer = page.timed(lambda: page.page.keyboard.press("ArrowRight"), key=True)
        run.gamma.append(answer)
        # read off the readout, not asked of the kernel: a query would keep it busy
        found = re.search(r"gamma = ([0-9.]+)", answer.readout)
        run.gamma_values.append(float(found.group(1)) if found else float("nan"))
    return run


def report(run: "ExplorerRun", label: str) -> dict:
    """Print a drive's latencies (``label`` first) and return them as one JSON-ready dict
    (kinds, per-drag and per-key milliseconds, :meth:`ExplorerRun.figures`)."""
    print(f"\n{label} drags, release -> canvas settled (ms): "
          f"{[round(d.canvas_ms) for d in run.drags]}")
    print(f"{label} drags, release -> readout (ms): {[round(d.readout_ms) for d in run.drags]}")
    print(f"gamma key -> readout (ms): {[round(g.readout_ms) for g in run.gamma]}; "
          f"values {run.gamma_values}")
    print("figures:", json.dumps(run.figures()))
    return {"kinds": run.kinds, "canvas_ms": [d.canvas_ms for d in run.drags],
            "readout_ms": [d.readout_ms for d in run.drags],
            "gamma_ms": [g.readout_ms for g in run.gamma], "figures": run.figures(),
            "note": "one run on the machine the suite ran on; a shared machine inflates them"}


def drive_explorer(page: NotebookPage, drags: int = 20, keys: int = 4,
                   variable: str = "explorer") -> ExplorerRun:
    """Drag obstacle 0 and the start of the explorer in turn, then move gamma by keyboard.

    The notebook must have run (``variable`` names the Explorer in its kernel). Drag ``i``
    moves obstacle 0 (even ``i``) or the start (odd ``i``), by about 6 % of the figure's
    width (the obstacle) or 5 % of its height (the start), there and back in turn; each is
    timed from the mouse's release (:meth:`NotebookPage.timed`). Then ``keys`` presses of
    the right arrow on the focused gamma slider, each timed to the readout's change.
    """
    state = lambda: json.loads(page.execute(f"print(_json.dumps(_lmcore_state({variable})))"))
    page.execute(_EXPLORER_STATE)
    cell = page.page.locator(".lmcore-readout").first
    cell.scroll_into_view_if_needed()
    index = page.page.evaluate(
        "() => [...document.querySelectorAll('.jupyter-matplotlib-figure')].findIndex("
        "f => f.closest('.jp-OutputArea').querySelector('.lmcore-readout'))")
    box = page.canvas_box(index)
    page.start_watch(index, ".lmcore-readout")

    def moved(i, kind, before):
        key = "obstacle0" if kind == "obstacle" else "start_xy"
        return state()[key] != before[key]
    return _gestures(page, box, ExplorerRun(), drags, keys, lambda i: state(), moved,
                     lambda: state()["message"])


def drive_app(page: AppPage, drags: int = 10, keys: int = 2,
              scenario: str = "wall") -> ExplorerRun:
    """:func:`drive_explorer` for the explorer Voila serves (``notebooks/apps/explorer.ipynb``).

    Voila gives no way to ask the kernel where things are, so the targets come from an
    Explorer of ``scenario`` built here at the page's size (72 dpi, as ipympl draws it);
    after a drag there the next goes back, so the targets alternate between two places.
    The obstacle moves up by 5 % of the canvas' height (the wall moved sideways leaves the
    outcome, and so the readout, as it was).
    Each drag must change the readout (:meth:`Page.timed` waits for that); ``moved`` is
    None (not asked).

    Raises
    ------
    RuntimeError
        The page's canvas is not the size of the Explorer built here (the targets would
        miss).
    """
    import matplotlib

    from lmcore.labs.widgets import Explorer

    with matplotlib.rc_context({"figure.dpi": 72}):
        ex = Explorer(scenario)
    try:
        ex.fig.canvas.draw()
        state0 = explorer_state(ex)
        width = ex.fig.bbox.width
    finally:
        ex.close()
    page.page.locator(".lmcore-readout").first.scroll_into_view_if_needed()
    box = page.canvas_box(0)
    if abs(box["width"] - width) > 2:
        raise RuntimeError(f"the page's canvas is {box['width']:.0f} px wide, the Explorer "
                           f"built here {width:.0f} px: its targets would miss")
    page.start_watch(0, ".lmcore-readout")

    def before(i):
        there = (i // 2) % 2 == 1  # the previous drag of this kind moved it there
        (ox, oy), (sx, sy) = state0["obstacle"], state0["start"]
        return {"obstacle": [ox, oy - 0.05 if there else oy],
                "start": [sx, sy - 0.05 if there else sy]}
    return _gestures(page, box, ExplorerRun(), drags, keys, before, lambda i, k, s: None,
                     lambda: page.page.locator(".lmcore-readout").first.inner_text()[:200],
                     obstacle_step=(0.0, -0.05))


def drive_player(page: NotebookPage, variable: str = "player", play_steps: int = 30) -> dict:
    """Drag the episode player's step slider, then Play its last ``play_steps`` steps.

    Returns
    -------
    dict
        ``slider_step`` (the readout after the drag), ``kernel_step`` (the player's
        slider value then), ``slider_frames`` (canvas changes after the drag), ``play_from``,
        ``last``, ``fps`` (steps shown per second while playing, from the step readout),
        ``canvas_fps`` (canvas changes per second meanwhile), ``stopped_at`` (the readout
        when it stopped) and ``after_stop_changes`` (readout changes in the second after).
    """
    last = int(page.execute(f"print({variable}.slider.max)"))
    step = page.page.locator(".lmcore-step").first
    step.scroll_into_view_if_needed()
    index = page.page.evaluate(
        "() => { const figs = [...document.querySelectorAll('.jupyter-matplotlib-figure')];"
        " const i = figs.findIndex(f => f.closest('.jp-OutputArea').querySelector('.lmcore-step'));"
        " figs[i].closest('.jp-OutputArea').setAttribute('data-lm-player', '1'); return i; }")
    # the status line: the kernel writes it when it has drawn a step
    page.start_watch(index, "[data-lm-player] .lmcore-status")
    readout = step.locator(".widget-readout")
    # drag the slider's handle to 3/4 of its track
    handle, track = step.locator(".noUi-handle").first, step.locator(".noUi-base").first
    h, b = handle.bounding_box(), track.bounding_box()
    target = b["x"] + 0.75 * b["width"]
    drag = page.timed(lambda: page.drag({"x": 0, "y": 0, "width": 1, "height": 1},
                                        (h["x"] + h["width"] / 2, h["y"] + h["height"] / 2),
                                        (target, h["y"] + h["height"] / 2), moves=6))
    slider_step = int(readout.inner_text())
    kernel_step = int(page.execute(f"print({variable}.slider.value)"))
    # Play the last steps
    start = max(0, last - play_steps)
    page.execute(f"{variable}.slider.value = {start}")
    wait_for(lambda: readout.inner_text().strip() == str(start), 10, "the slider at the start")
    page.start_watch(index, "[data-lm-player] .lmcore-step .widget-readout")
    n0 = 0
    t_click = page.now()
    page.page.locator(".widget-play button").first.click()
    wait_for(lambda: readout.inner_text().strip() == str(last), 60, "Play reaching the last step")
    t_end = page.now()
    quiet_from = page.now()
    time.sleep(1.0)  # the observation window: nothing may change after the last step
    w = page.watch()
    texts = [(t, s) for t, s in w["texts"][n0:] if t >= t_click]
    shown = [(t, s) for t, s in texts if t <= t_end]
    after = [s for t, s in texts if t > quiet_from]
    span = (shown[-1][0] - shown[0][0]) / 1000 if len(shown) > 1 else float("nan")
    frames = [f for f in w["frames"] if shown and shown[0][0] <= f <= t_end]
    return {"slider_step": slider_step, "kernel_step": kernel_step,
            "slider_frames": len(drag.frames), "play_from": start, "last": last,
            "fps": (len(shown) - 1) / span if span == span and span > 0 else 0.0,
            "canvas_fps": len(frames) / span if span == span and span > 0 else 0.0,
            "stopped_at": int(readout.inner_text()), "after_stop_changes": len(after),
            "steps_shown": [s for _, s in shown]}
