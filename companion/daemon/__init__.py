"""The companion daemon (``companion run``): everything that talks to an autopilot.

The only part of ``companion`` that opens sockets and serial ports, runs an event loop or
reads a clock in flight. It is built on the control library (the rest of ``companion``:
types, geometry, airframes, allocation, trajectories, controllers, estimators), which knows
nothing of it. See docs/architecture.md.
"""
