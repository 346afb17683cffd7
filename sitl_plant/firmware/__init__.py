"""The emulated autopilot ("firmware") of the simulated vehicle: PX4-like modes, arming,
offboard rules, rate/attitude/position controllers, mixer, battery. No I/O: the MAVLink
bridge feeds it commands and setpoints and reads its state."""

from sitl_plant.firmware.ardupilot import ArduCopter
from sitl_plant.firmware.px4 import PX4

PERSONALITIES = {"px4": PX4, "ardupilot": ArduCopter}
