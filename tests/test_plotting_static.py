"""The static pictures of the notebooks: plotting.png and plotting.legend."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

from lmcore.labs import plotting  # noqa: E402


def test_png_is_a_png_of_the_figure():
    fig, (ax,) = plotting.new_figure(2, 1)
    ax.plot([0, 1], [0, 1])
    data = plotting.png(fig, dpi=50)
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    # width and height in the IHDR chunk: 2 x 1 inches at 50 dpi
    assert int.from_bytes(data[16:20], "big") == 100 and int.from_bytes(data[20:24], "big") == 50


def test_legend_adds_the_unlabelled_colours_after_the_labelled_artists():
    fig, (ax,) = plotting.new_figure(2, 1)
    ax.plot([0, 1], [0, 1], label="trajectory")
    legend = plotting.legend(ax, ("f_att", "ra"))
    assert [t.get_text() for t in legend.get_texts()] == [
        "trajectory", plotting.LEGEND_LABELS["f_att"], plotting.LEGEND_LABELS["ra"]]
    handles = legend.legend_handles
    assert handles[1].get_color() == plotting.COLORS["f_att"]
    assert matplotlib.colors.to_hex(handles[2].get_facecolor()) == plotting.COLORS["ra"]
