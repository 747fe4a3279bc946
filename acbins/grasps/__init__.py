"""Grasps: the success oracle and candidate sampling."""
