"""The fixed lower layers shared by env action levels and the agents: behavior options (reference
paths, speed profiles, stopping rules), pure pursuit / PID, and the three-layer waypoint grid."""
