"""Calibration of jaxsph models against measured traces (docs/calibration.md).

Modules: ``traces`` (load/validate/write stress traces), ``loss`` (C¹
interpolant, time-shifted windowed trace loss), ``uncertainty`` (Laplace /
Gauss–Newton covariance), ``acoustic`` (acoustic spall-strength estimate).
The spall fit itself is a later issue.
"""
