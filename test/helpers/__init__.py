"""Helpers shared by the tests: paths, the node and estimator as subprocesses, ROS clients, bags, signals."""
