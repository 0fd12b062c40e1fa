"""Stated limits on what a scenario may ask for.

Every limit here bounds the memory or time an accepted scenario can take, and each has its own
one-line message where it is checked (``lmcore.scenarios.scenario`` for scenario files, ``lmcore.method.world``
for ROS map images, read from the image header before decoding). The README's scenario section
lists them. The single-value limits are also the schema's ``maximum`` / ``minimum`` keywords
(``lmcore/scenarios/schema/scenario.schema.json``); ``tests/test_limits.py`` checks the two agree.

With every limit at its worst, one ``lmcore run`` stayed below 1.6 GB of memory in every case
measured (:data:`MEMORY_BOUND_BYTES` is the figure the README states): the map (at most
:data:`MAX_MAP_CELLS` bytes, plus the sensor's free-space map), the per-step records (at most
:data:`MAX_RAY_READINGS` ray readings of 32 bytes) and the Bayesian predictor's area rasters
(at most :data:`MAX_AREA_CELLS` cells per hypothesis, and :data:`MAX_AREA_SNAPSHOT_CELLS`
one-byte cells over all the per-step copies it keeps for drawing). The time of drawing the
obstacles into the map is bounded by :data:`MAX_RASTER_CELL_TESTS`.
"""

import math

#: Largest map, in cells (rows x cols), for shape maps and ROS map images alike.
#: 5e7 cells is a 354 m square at 0.05 m; the bundled maps have at most 0.7 M cells.
MAX_MAP_CELLS = 50_000_000

#: Largest magnitude, in metres, of any size or length (map width and height, radii,
#: thicknesses, resolution, step, goal tolerance). 1000 km: far beyond any UGV map, and small
#: enough that squares and sums never overflow a float.
MAX_COORDINATE = 1.0e6

#: Largest magnitude, in metres, of a position: start, goal, obstacle points, a ROS map's
#: origin. 1e7 m holds UTM coordinates (eastings below 1e6, northings below 1e7, as nav2 and
#: map_server take them). float64 resolves 1e7 m to 1.9e-9 m, a 500,000th of the finest cell
#: (MIN_RESOLUTION, 1 mm), and squares of positions (1e14) stay far from overflow.
MAX_POSITION = 1.0e7

#: Finest map resolution (cell size) in metres: 1 mm.
MIN_RESOLUTION = 1.0e-3

#: Most LiDAR rays per scan (0.1 deg apart over 360 deg).
MAX_RAYS = 3600

#: Longest sensor range rho0, in metres. 30 m is the longest whose sensing sector the default
#: area cell (0.1 m, 1 % of the sector's area) measures within :data:`MAX_AREA_CELLS`:
#: the predictor's raster spans 3 rho0, (3 * 30 / 0.1)^2 = 810,000 cells.
MAX_SENSOR_RANGE = 30.0

#: Most time steps of one episode.
MAX_STEPS = 100_000

#: Most ray readings one episode records (``max_steps * rays``; 32 bytes each: angle, range
#: and hit point), e.g. 100,000 steps of 100 rays or 55,000 steps of the default 181.
MAX_RAY_READINGS = 10_000_000

#: Gains of the potential field (eqs. 1-2): ``xi`` in [MIN_GAIN, MAX_GAIN], ``eta`` 0 or in
#: that range. Beyond them the forces underflow or overflow a float.
MIN_GAIN = 1.0e-6
MAX_GAIN = 1.0e6

#: Smallest step Delta in metres (0.1 mm).
MIN_STEP = 1.0e-4

#: Most steps Delta within the sensor range (``range / step``): Group A and the AOI are built
#: from one sensing sector every Delta along up to rho0 (method.md section 5).
MAX_RANGE_STEPS = 1000

#: Most cells of the Bayesian predictor's area raster for one hypothesis. The raster covers
#: the AOI's bounding box, at most ``3 rho0`` on a side, so ``(3 range / area_resolution)^2``
#: is checked: 4e6 cells allow ``area_resolution`` 0.012 m at the default 8 m range, and the
#: default 1 % cell of every sector of at least 8 degrees up to 20 m. The total over an
#: episode is bounded by :data:`MAX_AREA_SNAPSHOT_CELLS`.
MAX_AREA_CELLS = 4_000_000

#: Most raster cells over an episode, ``max_steps`` times :func:`area_cells`: the Bayesian
#: predictor keeps a one-byte copy of ``RA`` per step for drawing (1 GB at this limit), and
#: every hypothesis it made with its ``aoi``, ``ra`` and AOI cell indices (~10 bytes per
#: cell). 17,361 steps at the default 8 m / 0.1 m. Measured worst case: a 1e6-cell raster for
#: 1000 steps with the stuck detector off, 1.6 GB peak (README).
MAX_AREA_SNAPSHOT_CELLS = 1_000_000_000

#: Most cell tests rasterising a scenario's obstacles may take (``lmcore.method.world.
#: raster_work``: each shape's bounding box clipped to the map, a polygon's once per edge; a
#: shape that fills its box, or the whole map, costs none). 2e9 tests take ~5 s (circles)
#: to ~20 s (polygons); 40 circles each covering half of the largest map (a 354 m square
#: at 0.05 m) are within it, 10,000 such circles (5e11 tests, hours) are refused at once.
MAX_RASTER_CELL_TESTS = 2_000_000_000

#: Longest scenario name and description, in characters.
MAX_NAME_CHARS = 200
MAX_DESCRIPTION_CHARS = 10_000

#: Most obstacles in one scenario.
MAX_OBSTACLES = 10_000

#: Most vertices of one polygon.
MAX_POLYGON_POINTS = 10_000

#: Largest scenario file, and largest ROS map YAML file, in bytes.
MAX_SCENARIO_BYTES = 50_000_000
MAX_MAP_YAML_BYTES = 1_000_000

#: Deepest nesting of arrays and objects in a scenario file (a valid one needs 5).
MAX_JSON_DEPTH = 20

#: Most problem lines one error report prints; the rest are counted.
MAX_REPORTED_PROBLEMS = 20

#: The memory bound the limits above keep one ``lmcore run`` (with ``--plot``) within.
MEMORY_BOUND_BYTES = 2_500_000_000


def area_cells(sensor_range: float, area_resolution: float) -> int:
    """The largest area raster one hypothesis can need, in cells.

    The raster covers the bounding box of ``X_t0 -> X_lm`` grown by ``rho0`` on every side,
    and ``|X_lm - X_t0| <= rho0``, so each side is at most ``3 rho0``.

    Parameters
    ----------
    sensor_range : float
        rho0 in metres.
    area_resolution : float
        Raster cell size in metres.

    Returns
    -------
    int
        ``ceil(3 rho0 / area_resolution)^2``.
    """
    return math.ceil(3.0 * sensor_range / area_resolution) ** 2
