"""The emulated autopilot ("firmware") of the simulated vehicle: PX4-like modes, arming,
offboard rules, rate/attitude/position controllers, mixer, battery. No I/O: the MAVLink
bridge feeds it commands and setpoints and reads its state."""

from sitl_plant.firmware.ardupilot import ArduCopter
from sitl_plant.firmware.autopilot import Autopilot

PERSONALITIES = {"px4": Autopilot, "ardupilot": ArduCopter}
