"""Perception: stamped scans / clouds and odometry -> what the OCP constrains.

Modules (one concern each; numpy, numba and pcmpc's core only):

* ``types``     poses, odometry, field of view, stamped measurements
* ``observed``  the observed (known-free) region of a scan, its boundary with unknown
                space as points, and the memory of observed regions
* ``memory``    short-term memory of obstacle points (ego-motion compensated, bounded)
* ``clusters``  Euclidean segmentation of a cloud
* ``tracker``   constant-velocity Kalman tracks of clusters; static / moving; prediction
* ``config``    PerceptionConfig and its sections (YAML in and out)
* ``pipeline``  the per-step pipeline the controller runs (Perception -> Scene)
"""

from .clusters import Clusters, segment
from .config import (
    ClusterConfig,
    MemoryConfig,
    PerceptionConfig,
    TrackerConfig,
    UnknownSpace,
    UnknownSpaceConfig,
    load_perception_config,
    save_perception_config,
)
from .memory import MemoryUpdate, PointMemory
from .observed import Boundary, ObservedMemory, ObservedRegion, SectorKind
from .pipeline import Perception, Scene, TrackedObstacle
from .tracker import Tracker, TrackPrediction, TrackSet, TrackerUpdate, predict
from .types import FieldOfView, Measurement, Odometry, Pose2D, wrap_angle

__all__ = [
    "Boundary",
    "ClusterConfig",
    "Clusters",
    "FieldOfView",
    "Measurement",
    "MemoryConfig",
    "MemoryUpdate",
    "ObservedMemory",
    "ObservedRegion",
    "Odometry",
    "Perception",
    "PerceptionConfig",
    "PointMemory",
    "Pose2D",
    "Scene",
    "SectorKind",
    "TrackPrediction",
    "TrackedObstacle",
    "TrackSet",
    "Tracker",
    "TrackerConfig",
    "TrackerUpdate",
    "UnknownSpace",
    "UnknownSpaceConfig",
    "load_perception_config",
    "predict",
    "save_perception_config",
    "segment",
    "wrap_angle",
]
