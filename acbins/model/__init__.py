"""Models: PointNet++, the GoNet and GraspNet CVAEs, the grasp evaluator, training."""
