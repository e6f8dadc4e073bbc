"""Calibration of jaxsph models against measured traces (see README).

This version ships the package skeleton only; the spall fit is a later issue.
"""
