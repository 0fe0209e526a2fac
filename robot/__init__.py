"""Robot models, kinematics and (later) accuracy/stiffness maps and placement."""
