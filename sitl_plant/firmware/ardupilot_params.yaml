# The parameters the emulated ArduCopter adds to PX4's (sitl_plant/firmware/ardupilot.py), under
# ArduCopter's names and units (cm, cm/s); the same form as px4_params.yaml.
GUID_OPTIONS: {default: 0, min: 0, max: 255, integer: true, description: "guided mode options"}
GUID_TIMEOUT: {default: 3.0, min: 0.1, max: 5.0, description: "guided attitude target timeout, s"}
WPNAV_SPEED: {default: 1000.0, min: 10.0, max: 2000.0, description: "horizontal speed, cm/s"}
WPNAV_SPEED_UP: {default: 250.0, min: 10.0, max: 1000.0, description: "climb speed, cm/s"}
WPNAV_SPEED_DN: {default: 150.0, min: 10.0, max: 500.0, description: "descent speed, cm/s"}
LAND_SPEED: {default: 50.0, min: 30.0, max: 200.0, description: "final landing speed, cm/s"}
DISARM_DELAY: {default: 10, min: 0, max: 127, integer: true, description: "auto-disarm delay, s"}
WPNAV_RADIUS: {default: 200.0, min: 5.0, max: 1000.0, description: "waypoint radius, cm"}
RTL_ALT: {default: 1500.0, min: 200.0, max: 300000.0, description: "return altitude, cm"}
WP_YAW_BEHAVIOR: {default: 2, min: 0, max: 2, integer: true, description: "auto heading: 0 kept, 1 face next waypoint, 2 the same except in RTL"}
