"""Every notebook and student exercise as a student runs it: JupyterLab, Chromium, Run All.

For each: Run All, the kernel idle afterwards (sampled, and no ipympl traffic while nothing
happens), no error output (the student stubs' NotImplementedError excepted), no "Error
displaying widget", every ipympl canvas drawn, no figure wider than its output area at a
1280 x 800 window (a laptop) with the file browser open. Each lab notebook is then saved
(``docmanager:save``, what autosave does after two minutes): to git, through the clean filter
``bash run.sh setup`` installs, it is the committed file (``git status --porcelain
notebooks/`` empty, in a scratch repository holding the committed notebook). Then in the
explorer (06) 20 drags and gamma from the keyboard; in the episode players (02-04) the step
slider dragged and Play.

The latencies and frame rates are printed and written to ``results/browser/``. They are
what this (shared, 2-core) machine gave; the targets are checked by ``lmcore bench``.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
import shutil
import subprocess
import tempfile
import time

import pytest

from tools import browser as lb

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = sorted(p.name for p in (ROOT / "notebooks").glob("*.ipynb"))
STUDENT = sorted(f"exercises/student/{p.name}"
                 for p in (ROOT / "notebooks" / "exercises" / "student").glob("*.ipynb"))
#: The notebooks showing an episode player (02 and 03; 04 has none).
PLAYERS = [n for n in NOTEBOOKS if "EpisodePlayer(" in (ROOT / "notebooks" / n).read_text()]
EXPLORER = [n for n in NOTEBOOKS if n.startswith("06")]
#: A resting lab: the kernel shows idle in at least this share of samples over 2 s.
IDLE_SHARE = 0.95

_spec = importlib.util.spec_from_file_location("refresh_notebooks",
                                               ROOT / "scripts" / "refresh_notebooks.py")
refresh = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(refresh)


class Opened:
    """A notebook after Run All, with what was seen right after it."""

    def __init__(self, server, chromium, name):
        self.name = name
        try:
            self.page = lb.NotebookPage(chromium, server, f"notebooks/{name}")
        except TimeoutError as exc:
            # JupyterLab started no kernel for the page (seen once in CI, at 06): said in
            # the log with what the page showed, then opened once more on a new page; a
            # second failure fails the notebook's tests
            print(f"\n{name}: opening it failed, opening it once more: {exc}")
            self.page = lb.NotebookPage(chromium, server, f"notebooks/{name}")
        t0 = time.monotonic()
        self.page.run_all()
        self.run_s = time.monotonic() - t0

    def close(self):
        self.page.close()


@pytest.fixture(scope="module", params=NOTEBOOKS + STUDENT)
def notebook(request, lab_server, chromium):
    """One notebook opened and run; the tests of one notebook share it (module scope and
    one parameter: pytest runs them one notebook after the other)."""
    opened = Opened(lab_server, chromium, request.param)
    yield opened
    opened.close()


def test_run_all_leaves_the_kernel_idle(notebook):
    page = notebook.page
    page.settle()  # the last canvases' first draws; a loop never settles (TimeoutError)
    t0 = page.now()
    share = page.idle_fraction(2.0)  # one window of rest: the kernel sampled, traffic counted
    traffic = page.traffic(t0)
    draws = traffic.get("sent:comm_msg:draw", 0)
    assert draws == 0, f"{notebook.name}: the page asked for {draws} draws while at rest"
    assert share >= IDLE_SHARE, (
        f"{notebook.name}: kernel idle in {share:.0%} of samples after Run All "
        f"(traffic at rest: {traffic})")


def test_no_error_outputs(notebook):
    errors = notebook.page.error_outputs()
    if notebook.name.startswith("exercises/student/"):
        # the stubs raise NotImplementedError by design; Run All stops at the first one
        errors = [e for e in errors if e.get("ename") != "NotImplementedError"]
    text = [f"cell {e['cell']}: {e.get('ename') or e.get('name')}: "
            f"{e.get('evalue') or e.get('text', '')[:300]}" for e in errors]
    assert not errors, f"{notebook.name}: " + "; ".join(text)


def test_widgets_display_and_figures_fit(notebook):
    page = notebook.page
    assert page.widget_errors() == 0, f"{notebook.name}: 'Error displaying widget'"
    report = page.figure_report()
    expected = len(page.widget_cells())
    print(f"{notebook.name}: {len(report)} ipympl figures in {expected} widget cells; "
          + ", ".join(f"{r['canvas_width']:.0f}/{r['output_width']:.0f} px" for r in report))
    blank = [r["cell"] for r in report if r["ink"] <= 1]
    assert not blank, f"{notebook.name}: blank ipympl canvas in cells {blank}"
    wide = [f"cell {r['cell']}: {r['figure_right'] - r['output_right']:.0f} px past the right edge"
            f" ({r['canvas_width']:.0f} px canvas, {r['output_width']:.0f} px output area)"
            for r in report if r["figure_right"] > r["output_right"] + 0.5]
    assert not wide, f"{notebook.name}: figures cut off: " + "; ".join(wide)


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True,
                          text=True).stdout


@pytest.mark.parametrize("notebook", NOTEBOOKS, indirect=True)
def test_saving_after_run_all_leaves_git_clean(notebook, lab_server):
    """Run All, then save as autosave would: git status shows nothing (the clean filter of
    ``.gitattributes``, as ``bash run.sh setup`` installs it, in a scratch repository whose
    one commit is the notebook as committed here)."""
    page = notebook.page
    saved = lab_server.root / "notebooks" / notebook.name
    before = saved.stat().st_mtime_ns
    page.page.evaluate("async () => { window.jupyterapp.shell.activateById(window.lmPanel.id);"
                       " await window.jupyterapp.commands.execute('docmanager:save'); }")
    lb.wait_for(lambda: saved.stat().st_mtime_ns != before and not page.page.evaluate(
        "() => window.lmPanel.context.model.dirty"), 30, f"{notebook.name} saved")
    with tempfile.TemporaryDirectory(prefix="lmcore-git-") as folder:
        repo = Path(folder)
        (repo / "notebooks").mkdir()
        shutil.copy(ROOT / ".gitattributes", repo / ".gitattributes")
        shutil.copy(ROOT / "notebooks" / notebook.name, repo / "notebooks" / notebook.name)
        _git(repo, "init", "-q")
        refresh.install_git_filter(repo)
        _git(repo, "add", ".")
        _git(repo, "-c", "user.name=lmcore", "-c", "user.email=lmcore@localhost", "commit",
             "-q", "-m", "as committed")
        shutil.copy(saved, repo / "notebooks" / notebook.name)
        status = _git(repo, "status", "--porcelain", "notebooks/")
        diff = _git(repo, "diff", "--stat", "notebooks/") + _git(repo, "diff", "notebooks/")
    assert status == "", (f"{notebook.name}: saved after Run All, git status shows "
                          f"{status.strip()!r}; the difference:\n{diff[:3000]}")


@pytest.mark.parametrize("notebook", EXPLORER, indirect=True)
def test_explorer_drags_and_gamma_answer_and_the_kernel_rests(notebook, artefact):
    page = notebook.page
    run = lb.drive_explorer(page, drags=20, keys=4)
    artefact("explorer_latency.json", lb.report(run, "explorer"))
    not_moved = [i for i, m in enumerate(run.moved) if not m]
    assert not not_moved, f"drags {not_moved} did not move the {run.kinds[not_moved[0]]}"
    no_picture = [i for i, d in enumerate(run.drags) if not d.frames]
    assert not no_picture, f"drags {no_picture}: the canvas did not change"
    rises = [b > a for a, b in zip(run.gamma_values, run.gamma_values[1:])]
    assert all(rises), f"gamma did not rise with each key press: {run.gamma_values}"
    t_key = page.page.evaluate("() => __lm.keys.at(-1)")
    rest = page.seconds_to_rest(t_key)  # the last interaction, to the kernel's last idle
    print(f"kernel idle {rest:.2f} s after the last key press")
    assert rest <= 1.0, f"the kernel went idle {rest:.2f} s after the last interaction"
    t0 = page.now()
    share = page.idle_fraction(2.0)
    assert share >= IDLE_SHARE, f"kernel idle in {share:.0%} of samples after the drags"
    assert page.traffic(t0).get("sent:comm_msg:draw", 0) == 0, "draws requested at rest"


@pytest.mark.parametrize("notebook", PLAYERS, indirect=True)
def test_player_slider_and_play(notebook, artefact):
    page = notebook.page
    result = lb.drive_player(page)
    print(f"\n{notebook.name}: slider dragged to {result['slider_step']} (kernel "
          f"{result['kernel_step']}); Play from {result['play_from']}: {result['fps']:.1f} "
          f"steps/s, canvas {result['canvas_fps']:.1f} frames/s, stopped at "
          f"{result['stopped_at']} of {result['last']}")
    artefact(f"player_{notebook.name[:2]}.json", result)
    assert result["kernel_step"] == result["slider_step"], "the slider and the player disagree"
    assert result["slider_frames"] > 0, "dragging the slider did not change the picture"
    assert result["stopped_at"] == result["last"], "Play did not stop at the last step"
    # at least half its nominal 10 steps/s means Play plays rather than stalls; the rate itself
    # is a speed figure, printed above and kept as an artefact, not a pass mark (on a loaded
    # 2-core machine it ran at 7-9.4 steps/s, with and without the change under test)
    assert result["fps"] >= 5, f"Play advanced at {result['fps']:.1f} steps/s"
    assert result["canvas_fps"] >= 5, f"the canvas changed {result['canvas_fps']:.1f} times/s"
    assert result["after_stop_changes"] == 0, "the step kept changing after Play stopped"


#: The notebook whose links to docs/method.md are followed (01: the forces, section 3).
LINKED = [n for n in NOTEBOOKS if n.startswith("01")]

#: The rendered links to docs/method.md (JupyterLab resolves ``../docs/method.md`` against
#: the notebook's folder and writes the download URL, ``/files/docs/method.md?_xsrf=...``).
_METHOD_LINKS = """() => Array.from(document.querySelectorAll(
    '.jp-NotebookPanel:not(.lm-mod-hidden) .jp-RenderedMarkdown a'))
  .filter((a) => new URL(a.href).pathname.endsWith('docs/method.md'))
  .map((a) => ({path: new URL(a.href).pathname, href: a.href}))"""
#: The links as written in the notebook's markdown cells (the model, every cell).
_WRITTEN = """() => window.lmPanel.content.model.sharedModel.cells
  .filter((c) => c.cell_type === 'markdown')
  .flatMap((c) => Array.from(c.source.matchAll(/\\]\\(([^)#\\s]*docs\\/method\\.md)/g),
                             (m) => m[1]))"""

_STATUS = """async (url) => (await fetch(url, {credentials: 'same-origin'})).status"""


@pytest.mark.parametrize("notebook", LINKED, indirect=True)
def test_method_link_and_data_file_are_reachable(notebook, lab_server):
    """Issue 20, item 5: the server's root is the student lab's (``tools/lab.py``, as
    ``bash run.sh lab`` stages it). In the rendered notebook each link to
    ``../docs/method.md`` is fetched from the page as JupyterLab resolved it (its ``href``):
    200, not 404; ``data/scenarios/wall.json``, which 00 asks the reader to open, is in the
    lab's file browser (the contents API lists it; it downloads)."""
    page = notebook.page.page
    written = page.evaluate(_WRITTEN)
    assert written and set(written) == {"../docs/method.md"}, written
    links = lb.wait_for(lambda: page.evaluate(_METHOD_LINKS), 30,
                        f"{notebook.name}: a rendered link to ../docs/method.md")
    statuses = {link["href"]: page.evaluate(_STATUS, link["href"]) for link in links}
    print(f"\n{notebook.name}: {len(written)} links to ../docs/method.md, {len(links)} "
          f"rendered, {links[0]['path']}: HTTP {statuses[links[0]['href']]}")
    assert all(link["path"] == "/files/docs/method.md" for link in links), links
    bad = {href: status for href, status in statuses.items() if status != 200}
    assert not bad, f"{notebook.name}: links to docs/method.md answered {bad}"
    listed = page.evaluate("""async () => (await window.jupyterapp.serviceManager.contents
        .get('data/scenarios', {content: true})).content.map((item) => item.name)""")
    assert "wall.json" in listed, f"data/scenarios in the lab's file browser: {listed}"
    download = page.evaluate("""async () => await window.jupyterapp.serviceManager.contents
        .getDownloadUrl('data/scenarios/wall.json')""")
    assert page.evaluate(_STATUS, download) == 200, download
    assert not (lab_server.root / "notebooks" / "exercises" / "solutions").exists()
