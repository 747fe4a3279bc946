"""Grasp sources: Acronym-style folders and files."""
