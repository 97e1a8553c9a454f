"""Pure math over numpy arrays: rigid transforms, kinematics, scenario geometry."""
