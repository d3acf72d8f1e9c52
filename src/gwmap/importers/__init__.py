"""Measured data in: readers of A-scans and pose logs, and their assembly into a scan set.

``gwmap import`` reads A-scans (NPZ, MAT v5 / v7.3, a CSV folder, MFMC) into
:class:`~gwmap.importers.raw.RawFrames`, places each frame with the crawler's
pose log (CSV or a ROS 2 bag) and the probe file's mount, checks the data frame
by frame and writes ``scans.h5`` (:mod:`gwmap.scans`).
"""
