"""What ``bash run.sh lab`` and ``bash run.sh demo`` serve (issue 20, items 1, 5 and 9).

Each server is started as a student or an instructor starts it, through ``run.sh`` (on a
free port of 127.0.0.1, with a token, private runtime, settings and workspace folders), and
asked over HTTP: no browser is needed. Stopped by its own process id.

- item 1: the student lab (root ``build/lab/``) holds no solution notebook and no nbgrader
  file; ``--instructor`` serves everything.
- item 5: the notebooks' links to ``docs/method.md`` and the data files they name are
  served (``/files/``: 200); the server (and so a terminal's shell) has the venv's ``bin``
  first on ``PATH``, and a terminal finds ``lmcore``.
- item 9: nbgrader's lab extensions are disabled in the student lab (kept for the
  instructor) and its server extensions not loaded (no "No nbgrader_config.py" warning); no
  news pop-up and no update check; the Voila page asks no CDN and loads no nbgrader
  extension; the explorer's readout is a padded HTML table.
"""

from __future__ import annotations

import asyncio
from html.parser import HTMLParser
import json
import os
from pathlib import Path
import posixpath
import re
import secrets
import signal
import socket
import subprocess
import time
import urllib.error
import urllib.request

import pytest

ROOT = Path(__file__).resolve().parents[1]
VENV_BIN = ROOT / ".venv" / "bin"
NBGRADER_PLUGINS = ["@jupyter/nbgrader:formgrader", "@jupyter/nbgrader:create-assignment",
                    "@jupyter/nbgrader:menu", "@jupyter/nbgrader:assignment-list",
                    "@jupyter/nbgrader:course-list", "@jupyter/nbgrader:validate-assignment"]

pytestmark = pytest.mark.skipif(not (VENV_BIN / "jupyter").exists(),
                                reason="no .venv with jupyter (bash run.sh setup)")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class RunSh:
    """``bash run.sh <command> <args>`` as a server on a free port; stopped by its pid."""

    def __init__(self, tmp: Path, command: str, *args: str, probe: str = "/api/status"):
        self.token = secrets.token_hex(12)
        self.port = _free_port()
        self.log = tmp / f"{command}.log"
        self.probe = probe
        private = {name: str(tmp / name) for name in ("runtime", "settings", "workspaces",
                                                        "config")}
        env = dict(os.environ, JUPYTER_RUNTIME_DIR=private["runtime"],
                   JUPYTERLAB_SETTINGS_DIR=private["settings"],
                   JUPYTERLAB_WORKSPACES_DIR=private["workspaces"],
                   JUPYTER_CONFIG_DIR=private["config"])
        for name in ("JUPYTER_TOKEN", "JUPYTER_CONFIG_PATH", "JUPYTER_PATH", "VIRTUAL_ENV"):
            env.pop(name, None)
        if command == "lab":
            extra = [f"--ServerApp.port={self.port}", "--ServerApp.port_retries=0",
                     f"--IdentityProvider.token={self.token}"]
        else:
            extra = [f"--Voila.port={self.port}", "--Voila.port_retries=0",
                     f"--token={self.token}"]
        self._out = open(self.log, "w")
        # run.sh execs the server: this pid is the server's
        self.process = subprocess.Popen(["bash", str(ROOT / "run.sh"), command, *args, *extra],
                                        cwd=ROOT, env=env, stdout=self._out,
                                        stderr=subprocess.STDOUT, start_new_session=True)
        deadline = time.monotonic() + 600  # run.sh's setup may install first
        while True:
            if self.process.poll() is not None:
                raise RuntimeError(f"run.sh {command} exited: {self.log.read_text()[-2000:]}")
            try:
                self.get(self.probe, timeout=2)
                break
            except urllib.error.HTTPError:
                break  # it answered
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.3)

    def url(self, path: str) -> str:
        sep = "&" if "?" in path else "?"
        return f"http://127.0.0.1:{self.port}{path}{sep}token={self.token}"

    def get(self, path: str, timeout: float = 30):
        with urllib.request.urlopen(self.url(path), timeout=timeout) as r:
            return r.status, r.read()

    def status(self, path: str) -> int:
        try:
            return self.get(path)[0]
        except urllib.error.HTTPError as exc:
            return exc.code

    def json(self, path: str):
        return json.loads(self.get(path)[1])

    def environment(self) -> dict:
        raw = Path(f"/proc/{self.process.pid}/environ").read_bytes()
        return dict(item.split("=", 1) for item in raw.decode().split("\0") if "=" in item)

    def stop(self):
        if self.process.poll() is None:
            os.kill(self.process.pid, signal.SIGTERM)
            try:
                self.process.wait(30)
            except subprocess.TimeoutExpired:
                os.kill(self.process.pid, signal.SIGKILL)
                self.process.wait(5)
        self._out.close()


@pytest.fixture(scope="module")
def student(tmp_path_factory):
    server = RunSh(tmp_path_factory.mktemp("student"), "lab")
    yield server
    server.stop()


@pytest.fixture(scope="module")
def instructor(tmp_path_factory):
    server = RunSh(tmp_path_factory.mktemp("instructor"), "lab", "--instructor")
    yield server
    server.stop()


def _names(server, path: str) -> set[str]:
    return {item["name"] for item in server.json(f"/api/contents/{path}")["content"]}


def _walk(server, path: str = ""):
    """Every path the contents API lists (data/ is not entered: only scenario files)."""
    for item in server.json(f"/api/contents/{path}")["content"]:
        yield item["path"]
        if item["type"] == "directory" and item["path"] != "data":
            yield from _walk(server, item["path"])


def _page_config(server) -> dict:
    page = server.get("/lab")[1].decode()
    match = re.search(r'<script id="jupyter-config-data" type="application/json">(.*?)</script>',
                      page, re.S)
    return json.loads(match.group(1))


# -- item 1: the student lab holds no solutions; --instructor serves them --------------------
def test_student_lab_serves_no_solutions(student):
    paths = list(_walk(student))
    assert not [p for p in paths if "solutions" in p or "nbgrader" in p
                or p.endswith("exercises/README.md") or p.startswith("docs/book")], paths
    assert _names(student, "notebooks/exercises") == {"student"}
    assert {f"ex0{i}" for i in range(1, 5)} <= {n[:4] for n in
                                                 _names(student, "notebooks/exercises/student")}
    assert "00-start-here.ipynb" in _names(student, "notebooks")
    assert "explorer.ipynb" in _names(student, "notebooks/apps")
    for path in ("/files/notebooks/exercises/solutions/ex01-at-and-lt-by-hand.ipynb",
                 "/files/notebooks/exercises/nbgrader_config.py",
                 "/api/contents/notebooks/exercises/solutions"):
        assert student.status(path) == 404, path
    # and it opens on the notebooks
    with urllib.request.urlopen(student.url("/"), timeout=30) as r:
        assert "/lab/tree/notebooks" in r.geturl()


def test_instructor_lab_serves_everything(instructor):
    assert {"solutions", "student"} <= _names(instructor, "notebooks/exercises")
    assert instructor.status(
        "/files/notebooks/exercises/solutions/ex01-at-and-lt-by-hand.ipynb") == 200
    assert instructor.status("/files/docs/method.md") == 200


# -- item 5: links and files the notebooks name; the terminal finds lmcore -------------------
def _method_links(server):
    """(notebook path, link target) for every link to docs/method.md in the served notebooks."""
    for path in _walk(server):
        if path.endswith(".ipynb"):
            nb = server.json(f"/api/contents/{path}")["content"]
            for cell in nb["cells"]:
                if cell["cell_type"] == "markdown":
                    for target in re.findall(r"\]\(([^)#\s]*docs/method\.md)", cell["source"]):
                        yield path, target


def test_method_links_and_data_files_are_served(student):
    links = list(_method_links(student))
    assert len(links) >= 9, links  # 01-05, ex01, ex03
    for notebook, target in links:
        resolved = posixpath.normpath(posixpath.join(posixpath.dirname(notebook), target))
        assert student.status(f"/files/{resolved}") == 200, (notebook, target, resolved)
    assert student.status("/files/data/scenarios/wall.json") == 200
    assert student.status("/files/data/scenarios/u_trap.json") == 200


def test_lab_server_has_the_venv_first_on_path(student):
    env = student.environment()
    assert env["PATH"].split(os.pathsep)[0] == str(VENV_BIN)
    assert env["VIRTUAL_ENV"] == str(ROOT / ".venv")


def test_lab_terminal_finds_lmcore(student):
    """Open a terminal as the lab does and run ``python -m lmcore --help`` in it."""
    from tornado.httpclient import HTTPRequest
    from tornado.websocket import websocket_connect

    request = urllib.request.Request(student.url("/api/terminals"), data=b"{}", method="POST",
                                     headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(request, timeout=30) as r:
        name = json.loads(r.read())["name"]

    async def run() -> str:
        ws = await websocket_connect(HTTPRequest(
            student.url(f"/terminals/websocket/{name}").replace("http", "ws", 1)))
        await ws.write_message(json.dumps(
            ["stdin", "cd data && python -c 'import lmcore, sys; print(\"LM\" \"OK\", "
                      "sys.prefix)' && python -m lmcore --help | head -1\r"]))
        out = ""
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not re.search(r"LMOK.*\n(.|\n)*\S", out):
            msg = await asyncio.wait_for(ws.read_message(), 60)
            if msg is None:
                break
            kind, *rest = json.loads(msg)
            if kind == "stdout":
                out += rest[0]
            if "No module named" in out:
                break
        ws.close()
        return out

    try:
        out = asyncio.run(run())
    finally:
        request = urllib.request.Request(student.url(f"/api/terminals/{name}"), method="DELETE")
        urllib.request.urlopen(request, timeout=30).close()
    assert "No module named" not in out, out
    assert f"LMOK {ROOT / '.venv'}" in out, out


# -- item 9: nbgrader off for students, on for instructors; no news; Voila offline -----------
def test_student_lab_disables_nbgrader(student):
    disabled = _page_config(student)["disabledExtensions"]
    assert set(NBGRADER_PLUGINS) <= set(disabled), disabled
    assert student.status("/formgrader") == 404  # its server extension is not loaded
    assert "No nbgrader_config.py" not in student.log.read_text()


def test_instructor_lab_keeps_nbgrader(instructor):
    disabled = _page_config(instructor).get("disabledExtensions", [])
    assert not [p for p in disabled if "nbgrader" in p], disabled


@pytest.mark.parametrize("who", ["student", "instructor"])
def test_no_news_and_no_update_check(who, request):
    server = request.getfixturevalue(who)
    setting = server.json("/lab/api/settings/@jupyterlab/apputils-extension:notification")
    props = setting["schema"]["properties"]
    assert props["fetchNews"]["default"] == "false"
    assert props["checkForUpdates"]["default"] is False


def test_voila_page_asks_no_cdn_and_loads_no_nbgrader(tmp_path):
    demo = RunSh(tmp_path, "demo", probe="/voila/static/")
    try:
        page = demo.get("/", timeout=300)[1].decode()
    finally:
        demo.stop()
    assert "explorer" in page.lower() or "jupyter-config-data" in page
    assert "cdn.jsdelivr.net" not in page and "fontawesome-free" not in page
    match = re.search(r'<script id="jupyter-config-data" type="application/json">(.*?)</script>',
                      page, re.S)
    config = json.loads(match.group(1))
    names = [e["name"] for e in config.get("federated_extensions", [])]
    assert not [n for n in names if "nbgrader" in n], names


class _Table(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags, self.headers, self.styles = [], [], []
        self._in_th = False

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        if tag == "th":
            self._in_th = True
            self.headers.append("")
            self.styles.append(dict(attrs).get("style") or "")

    def handle_endtag(self, tag):
        if tag == "th":
            self._in_th = False

    def handle_data(self, data):
        if self._in_th:
            self.headers[-1] += data


def test_readout_header_is_a_padded_table_when_nothing_fires(bundled):
    from lmcore.labs.widgets.readout import readout_html

    class Quiet:
        """The wall's episode with no method's alarm (every column but the first empty)."""

        def __init__(self, episode):
            self._episode = episode

        @property
        def predictions(self):
            return {name: None for name in self._episode.predictions}

        def __getattr__(self, name):
            return getattr(self._episode, name)

    _, episode = bundled("wall")
    quiet = Quiet(episode)
    for ep in (episode, quiet):
        table = _Table()
        table.feed(readout_html(ep))
        assert table.headers == ["method", "first alarm", "belief at alarm", "X_lm"]
        assert {"table", "thead", "tbody", "tr", "th", "td"} <= set(table.tags)
        for style in table.styles:  # every heading has room on its right
            right = re.search(r"padding:\s*\S+\s+(\d+)px", style)
            assert right and int(right.group(1)) >= 8, style
