"""The stage graph: one step module per stage, each holding that artifact's build, load and
summary (``STEP``), registered here in build order.

city → terrain; city + terrain → scene, nodes; city → sky; scene + nodes → atlas;
city + scene + nodes → lte; atlas + lte + sky + nodes → integrity; integrity → route → report.
"""

from __future__ import annotations

from pipeline.steps import atlas, city, integrity, lte, nodes, report, route, scene, sky, terrain
from pipeline.steps.base import Context, Step
from stages.city import CityError
from stages.lte import BaseStationError
from stages.route import RouteError
from stages.sky import EphemerisError
from stages.terrain import TerrainError

STEPS: dict[str, Step] = {m.STEP.name: m.STEP for m in (city, terrain, scene, nodes, sky, atlas,
                                                         lte, integrity, route, report)}

USER_ERRORS: tuple[type[Exception], ...] = (CityError, EphemerisError, BaseStationError,
                                            RouteError, TerrainError)

__all__ = ["STEPS", "USER_ERRORS", "Context", "Step"]
