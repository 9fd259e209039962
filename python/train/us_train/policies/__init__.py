"""Policies, one folder each (LeRobot style): configuration_*.py and modeling_*.py."""
