"""What the service offers: scenarios, robots, optimisers and its health."""

from __future__ import annotations

from fastapi import APIRouter

from viapoint import __version__
from viapoint.env import CATALOGUE, list_scenarios, load_scenario
from viapoint.optimizers import DEFAULT_OPTIMIZER, OPTIMIZERS
from viapoint.service.deps import ERRORS, ReadAccess, RunnerDep, SettingsDep, StoreDep
from viapoint.service.schemas import Health, OptimizerInfo, RobotInfo, ScenarioInfo

__all__ = ["router"]

router = APIRouter(tags=["catalogue"])
GUARDED = {401: ERRORS[401]}


@router.get("/scenarios", dependencies=[ReadAccess], responses=GUARDED)
def scenarios() -> list[ScenarioInfo]:
    out = []
    for name in list_scenarios():
        s = load_scenario(name)
        out.append(ScenarioInfo(**{"name": name, "description": s.description.strip(),
                    "robot": s.robot if isinstance(s.robot, str) else s.robot.name,
                    "obstacles": len(s.obstacles), "variants": {k: v.model_dump() for k, v in s.variants.items()}}))
    return out


@router.get("/robots", dependencies=[ReadAccess], responses=GUARDED)
def robots() -> list[RobotInfo]:
    return [RobotInfo(name=name, kind=type(r).__name__, description=r.description) for name, r in CATALOGUE.items()]


@router.get("/optimizers", dependencies=[ReadAccess], responses=GUARDED)
def optimizers() -> list[OptimizerInfo]:
    return [OptimizerInfo(name=name, description=s.description, default_budget=s.default_budget,
                          stochastic=s.stochastic, default=name == DEFAULT_OPTIMIZER,
                          options=s.options.model_json_schema())
            for name, s in OPTIMIZERS.items()]


@router.get("/health")
async def health(store: StoreDep, runner: RunnerDep, settings: SettingsDep) -> Health:
    """On the event loop, not the thread pool: it answers while every thread is busy."""
    return Health(status="ok", version=__version__, jobs=store.counts(), slots=runner.slots,
                  api_key_required=settings.api_key is not None)
