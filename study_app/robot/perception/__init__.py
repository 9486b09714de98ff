"""The robot's sensing (paper Sec. 4.4), and fault injection.

The LiDAR pipeline (runs on a simulated or a real scan; no simulator imports):

- :mod:`.scan` - :class:`LaserScan`, :class:`OdometryDelta`, :class:`SensorMount`;
- :mod:`.likelihood_field` - the map as a distance field / end-point likelihood;
- :mod:`.mcl` - Monte Carlo localisation (omni motion model, KLD resampling, recovery);
- :mod:`.scan_tracker` - background subtraction, clustering, Kalman people tracks;
- :mod:`.lidar` - :class:`LidarPerception`, the two together:
  ``update(scan, odom_delta, t_s) -> PerceptionOutput(pose, people, ...)``;
- :mod:`.evaluation` - accuracy of a run against ground truth.

The light model of that pipeline's output (perception level ``"model"``):

- :mod:`.tracking` - noisy person detections and a constant-velocity Kalman tracker;
- :mod:`.localisation` - the pose estimate with a slowly varying error, and a jump detector;
- :mod:`.faults` - :class:`SensorFaults`, faults to inject in a simulated task.
"""

from study_app.robot.perception.faults import SensorFaults
from study_app.robot.perception.lidar import LidarPerception, PerceptionOutput
from study_app.robot.perception.likelihood_field import LikelihoodField
from study_app.robot.perception.localisation import JumpDetector, LocalisationModel
from study_app.robot.perception.mcl import LocalisationEstimate, MonteCarloLocalisation
from study_app.robot.perception.scan import LaserScan, OdometryDelta, SensorMount
from study_app.robot.perception.scan_tracker import PersonDetection, ScanPeopleTracker
from study_app.robot.perception.tracking import Detection, PeopleTracker, detect_people

__all__ = [
    "Detection",
    "JumpDetector",
    "LaserScan",
    "LidarPerception",
    "LikelihoodField",
    "LocalisationEstimate",
    "LocalisationModel",
    "MonteCarloLocalisation",
    "OdometryDelta",
    "PeopleTracker",
    "PerceptionOutput",
    "PersonDetection",
    "ScanPeopleTracker",
    "SensorFaults",
    "SensorMount",
    "detect_people",
]
