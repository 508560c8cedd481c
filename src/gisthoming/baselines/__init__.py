"""The teach-and-repeat methods gisthoming is compared with, in the closed loop.

=============  ==================================================  ===========================
method         follows                                             stores
=============  ==================================================  ===========================
``matsumoto``  Matsumoto's VSRR (:mod:`.matsumoto`)                grey views, 3 per metre
``entropy``    Dame & Marchand's mutual-information homing,        grey key images, 3 per
               a simplified control law (:mod:`.entropy`)          metre (5 in ``tight``)
``bearnav``    Bearnav: ORB histogram heading, taught velocities   ORB features, 1 map image
               by odometry distance (:mod:`.bearnav`)              per metre; the velocities
=============  ==================================================  ===========================

Each is taught frame by frame (:func:`teacher`) and gives a route whose bytes
(``route.to_bytes()``) are what the method stores; :func:`load` reads them back. The simulator's
``--method`` repeats them with the same trials, seeds and scoring as gisthoming
(:func:`gisthoming.sim.runs.repeat_baseline_trial`).
"""

from __future__ import annotations

from gisthoming.baselines import bearnav, entropy, matsumoto
from gisthoming.baselines.common import (
    BaselineRepeater,
    BaselineRoute,
    BaselineStep,
    BaselineTeacher,
    unpack,
)
from gisthoming.baselines.sequence import ViewSequenceRoute
from gisthoming.errors import GisthomingError

#: The baseline methods, by name.
METHODS = (matsumoto.NAME, entropy.NAME, bearnav.NAME)

__all__ = ["METHODS", "BaselineRepeater", "BaselineRoute", "BaselineStep", "BaselineTeacher",
           "load", "teacher"]


def teacher(method: str, dense: bool = False) -> BaselineTeacher:
    """A teacher of ``method``'s routes.

    ``dense``: the entropy method's 5 key images per metre (the thesis's tight course).
    """
    if method == matsumoto.NAME:
        return matsumoto.teacher()
    if method == entropy.NAME:
        return entropy.teacher(entropy.TIGHT_SPACING_M if dense else entropy.SPACING_M)
    if method == bearnav.NAME:
        return bearnav.BearnavTeacher()
    raise GisthomingError(f"unknown baseline method {method!r} (one of {', '.join(METHODS)})")


def load(data: bytes) -> BaselineRoute:
    """A baseline route from its bytes (``route.to_bytes()``).

    Raises
    ------
    GisthomingError
        The bytes are not a baseline route, or of an unknown method.
    """
    method, settings, arrays = unpack(data)
    if method == bearnav.NAME:
        return bearnav.BearnavRoute.from_arrays(settings, arrays)
    if method in (matsumoto.NAME, entropy.NAME):
        route = ViewSequenceRoute.from_arrays(method, settings, arrays)
        if method == matsumoto.NAME:
            return matsumoto.attach(route)
        return entropy.attach(route)
    raise GisthomingError(f"a baseline route of unknown method {method!r}")
