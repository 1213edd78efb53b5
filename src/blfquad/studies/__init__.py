"""Flying and measuring: the one path that ``blfquad run``, ``blfquad reproduce`` and the
campaigns share.

Load a mission (:func:`load_mission`), build its controllers (:func:`build_controllers`), fly and
measure them (:func:`fly_mission`, :func:`measure_flight`) and write a mission's outputs
(:func:`write_mission_outputs`).  The chapter-2 manipulator studies are in
:mod:`blfquad.studies.manipulator`.
"""

from .controllers import build_controller, build_controllers
from .flights import ControllerFlight, MissionReport, flight_kwargs, fly_mission, measure_flight
from .missions import Mission, load_mission, mission_from_data
from .outputs import mission_text, write_mission_outputs

__all__ = ["ControllerFlight", "Mission", "MissionReport", "build_controller",
           "build_controllers", "flight_kwargs", "fly_mission", "load_mission",
           "measure_flight", "mission_from_data", "mission_text",
           "write_mission_outputs"]
