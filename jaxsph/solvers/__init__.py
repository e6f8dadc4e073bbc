"""Solvers: Total-Lagrangian SPH kinematics and forces (``tlsph``)."""
