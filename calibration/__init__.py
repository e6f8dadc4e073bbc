"""Calibration of jaxsph models against measured traces (docs/calibration.md).

Modules: ``traces`` (load/validate/write stress traces), ``loss`` (C¹
interpolant, time-shifted windowed trace loss), ``uncertainty`` (Laplace /
Gauss–Newton covariance), ``acoustic`` (acoustic spall-strength estimate),
``shots`` (the nonlocal law's shots and twins), ``posterior`` (NUTS),
``joint`` (several shots sharing Σ and D_crit), ``design`` (Fisher
information of candidate shots).
The spall fit itself is a later issue.
"""
