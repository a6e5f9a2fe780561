"""Preparation commands (``drpose-prepare``): convert official dataset files to the VideoPose3D layout."""
