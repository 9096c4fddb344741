"""The kinematic model of the body: skeletons of the two segment sets and forward kinematics from segment
orientations to keypoints (:mod:`~imubench.body.kinematics`, numpy; :mod:`~imubench.body.kinematics_torch`,
its differentiable twin), and the model's own error floor against the simulator's body
(:mod:`~imubench.body.floor`). Imported by module, so that importing the package compiles nothing."""
