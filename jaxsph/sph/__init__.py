"""SPH machinery shared by the solvers: kernels, reference bonds, mirror
ghosts, the current-configuration neighbour search and small linear algebra."""
