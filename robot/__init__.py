"""Robot models, kinematics, the error and stiffness models, accuracy/stiffness evaluation and placement."""
