"""Stated limits on what a scenario may ask for.

Every limit here bounds the memory or time an accepted scenario can take, and each has its own
one-line message where it is checked (``lmcore.scenario`` for scenario files, ``lmcore.world``
for ROS map images, read from the image header before decoding). The README's scenario section
lists them.
"""

#: Largest map, in cells (rows x cols), for shape maps and ROS map images alike.
#: 5e7 cells is a 354 m square at 0.05 m; the bundled maps have at most 0.7 M cells.
MAX_MAP_CELLS = 50_000_000
