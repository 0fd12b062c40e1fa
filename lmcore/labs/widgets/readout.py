"""An episode in words: the outcome, the stuck step and every method's first alarm."""

from __future__ import annotations

import html
import math

from lmcore.analysis.experiment import methods
from lmcore.predictors import predictors
from .scene import record_at

__all__ = ["key_step", "outcome_text", "format_point", "readout_html", "summary_text",
           "step_title", "caption_html", "step_lines", "step_html"]


def key_step(episode, name: str = "dbf") -> int:
    """The step worth looking at first: predictor ``name``'s alarm (the DBF's by default),
    else the last step.

    Parameters
    ----------
    episode : Episode
    name : str
        A predictor of the episode (the explorer passes the one whose threshold moved).

    Returns
    -------
    int
    """
    alarm = episode.predictions.get(name)
    return int(alarm.step) if alarm is not None else len(episode.records) - 1


def outcome_text(episode) -> str:
    """How the episode ended, in one phrase (``"goal reached after 212 steps"``)."""
    if episode.outcome == "goal":
        return f"goal reached after {episode.steps} steps"
    if episode.outcome == "stuck":
        return f"stuck at step {episode.stuck_step} ({episode.stuck_reason})"
    return f"{episode.outcome} at step {episode.steps}"


def step_title(name: str, t: int, episode) -> str:
    """A scene's step in one line: ``"wall, step 98 of 108 (stuck at step 108 (...))"``.

    Parameters
    ----------
    name : str
        The scenario's name.
    t : int
        The step shown (0-based, already clamped to the episode).
    episode : Episode
    """
    return f"{name}, step {t} of {episode.steps} ({outcome_text(episode)})"


def caption_html(name: str, t: int, episode, belief_text: str = "") -> str:
    """:func:`step_title` and the belief at the step (``belief_text``, e.g.
    ``"step 98: bel_LM = 0.950"``) as one line of HTML, for the line above a live canvas."""
    line = f"<b>{html.escape(step_title(name, t, episode))}</b>"
    if belief_text:
        line += f" &nbsp;&middot;&nbsp; Dynamic Bayesian filter, {html.escape(belief_text)}"
    return f"<div style='font-size:90%'>{line}</div>"


def format_point(p) -> str:
    """A point in metres as ``"(x, y)"`` with centimetres."""
    return f"({p[0]:.2f}, {p[1]:.2f})"


def _readout_rows(episode) -> list[tuple[str, str, str, str]]:
    """(method, first alarm, belief at alarm, X_lm) for every method, in display order."""
    rows = []
    for name, label in methods().items():
        alarm = episode.predictions.get(name)
        if alarm is None:
            rows.append((label, "no alarm", "", ""))
            continue
        lead = ""
        if episode.stuck_step is not None and alarm.step <= episode.stuck_step:
            lead = f" ({episode.stuck_step - alarm.step} before the stall)"
        rows.append((
            label, f"step {alarm.step}{lead}",
            "" if alarm.belief is None else f"{alarm.belief:.3f}",
            "" if alarm.x_lm is None else format_point(alarm.x_lm) + " m",
        ))
    return rows


def readout_html(episode) -> str:
    """The readout as HTML: the outcome line, then a table of every method's first alarm."""
    head = (f"<b>outcome:</b> {html.escape(outcome_text(episode))}; "
            f"<b>stuck step:</b> {episode.stuck_step if episode.stuck_step is not None else '-'}; "
            f"final position {format_point(episode.final_position)} m")
    dbf = episode.predictors.get("dbf")
    if dbf is not None:  # the threshold the DBF's alarm was judged by
        head += f"; DBF threshold gamma = {dbf.params.gamma:.2f}"
    for spec in predictors():  # and every other scored predictor's (its slider's value)
        predictor = episode.predictors.get(spec.name)
        if spec.name != "dbf" and spec.threshold is not None and predictor is not None:
            value = getattr(predictor.params, spec.threshold)
            head += f"; {html.escape(spec.label)} {spec.threshold} = {value:.2f}"

    # a proper table with padded cells: the header reads as four headings even when no
    # method fired and the data columns are empty
    pad = "padding:2px 12px 2px 0;text-align:left"
    header = "".join(f"<th style='{pad}'>{h}</th>"
                     for h in ("method", "first alarm", "belief at alarm", "X_lm"))
    cells = "".join(
        "<tr>" + "".join(f"<td style='{pad}'>{html.escape(c)}</td>" for c in row)
        + "</tr>" for row in _readout_rows(episode))
    return (f"<div>{head}</div><table style='border-collapse:separate'>"
            f"<thead><tr>{header}</tr></thead><tbody>{cells}</tbody></table>")


def step_lines(episode, t: int) -> list[str]:
    """What the predictors that explain themselves say at step ``t``, one line each.

    The look-ahead (a record with ``steps_ahead``): where its imagined robot stalls, or
    that it imagines none; the hazard (a record with ``contributions``, kept with
    ``keep_areas``): ``p(t)`` and its largest feature contributions to the logit, e.g.
    ``"Hazard (ours) at step 98: p = 0.62: lookahead +1.30, force_ratio +0.80,
    progress_10 -0.40"``.

    Parameters
    ----------
    episode : Episode
    t : int
        The inspected step.

    Returns
    -------
    list of str
        Plain text (empty when no predictor has anything to say at ``t``).
    """
    lines = []
    for spec in predictors():
        rec = record_at(episode.predictors.get(spec.name), t)
        if rec is None:
            continue
        if hasattr(rec, "steps_ahead"):
            if rec.x_lm is not None:
                lines.append(f"{spec.label} at step {t}: the imagined robot stalls "
                             f"{rec.steps_ahead} steps ahead at {format_point(rec.x_lm)} m "
                             f"(score {rec.score:.2f})")
            else:
                lines.append(f"{spec.label} at step {t}: no imagined stall (the imagined "
                             f"path ends at {format_point(rec.end)} m; score 0)")
        contributions = getattr(rec, "contributions", None)
        if contributions:
            value = getattr(rec, spec.score) if spec.score else math.nan
            terms = ", ".join(f"{name} {c:+.2f}" for name, c in contributions)
            lines.append(f"{spec.label} at step {t}: p = {value:.2f}: {terms} "
                         "(largest contributions to the logit)")
    return lines


def step_html(episode, t: int) -> str:
    """:func:`step_lines` as HTML, the readout's last lines (empty when there are none)."""
    lines = step_lines(episode, t)
    if not lines:
        return ""
    body = "<br>".join(html.escape(line) for line in lines)
    return f"<div class='lmcore-step-readout'>{body}</div>"


def summary_text(episode) -> str:
    """The readout as plain text, one line per fact (``Explorer.summary``)."""
    lines = [f"outcome: {outcome_text(episode)}",
             f"stuck step: {episode.stuck_step if episode.stuck_step is not None else '-'}"]
    for label, step, belief, x_lm in _readout_rows(episode):
        extra = "".join(f", {k} {v}" for k, v in (("belief", belief), ("X_lm", x_lm)) if v)
        lines.append(f"{label}: {step}{extra}")
    return "\n".join(lines)
