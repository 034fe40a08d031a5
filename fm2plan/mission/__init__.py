"""The mission file: its schema (:mod:`~fm2plan.mission.schema`) and its loading
(:mod:`~fm2plan.mission.load`).

:func:`load_mission` reads and validates a YAML file into a frozen :class:`Mission`, one
dataclass per section; every error is a :class:`~fm2plan.errors.MissionError` naming the field.
"""

from fm2plan.mission.load import load_mission, parse_mission
from fm2plan.mission.schema import (
    DEFAULT_OUTPUT_DIR,
    DEFAULT_SEED,
    DEFAULT_TEAM_NAME,
    FORMATS,
    MAX_ACCEL_MPS2,
    MAX_BANK_DEG,
    MAX_ENDURANCE_S,
    MAX_HEIGHT_M,
    MAX_SPEED_MPS,
    MAX_TEAMS,
    SHAPES,
    AirspaceConfig,
    AreaConfig,
    CoverageConfig,
    DemFiles,
    FlightConfig,
    FormationConfig,
    GaussianSpec,
    LandingConfig,
    LaunchConfig,
    Mission,
    OutputConfig,
    ProbabilityConfig,
    SensorConfig,
    SmoothingConfig,
    TeamConfig,
    TerrainConfig,
)

__all__ = [
    "DEFAULT_OUTPUT_DIR",
    "DEFAULT_SEED",
    "DEFAULT_TEAM_NAME",
    "FORMATS",
    "MAX_ACCEL_MPS2",
    "MAX_BANK_DEG",
    "MAX_ENDURANCE_S",
    "MAX_HEIGHT_M",
    "MAX_SPEED_MPS",
    "MAX_TEAMS",
    "SHAPES",
    "AirspaceConfig",
    "AreaConfig",
    "CoverageConfig",
    "DemFiles",
    "FlightConfig",
    "FormationConfig",
    "GaussianSpec",
    "LandingConfig",
    "LaunchConfig",
    "Mission",
    "OutputConfig",
    "ProbabilityConfig",
    "SensorConfig",
    "SmoothingConfig",
    "TeamConfig",
    "TerrainConfig",
    "load_mission",
    "parse_mission",
]
