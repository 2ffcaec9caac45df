"""Deformation, the third stage: how one body's shape becomes another's.

Per-facet deformation gradients (Sumner and Popovic 2004, :mod:`.gradients`)
say how each triangle of a body differs from the template's; the vertex solve
(:mod:`.vertex_solve`, a conjugate-gradient solve in ``jax.scipy``) turns
deformation gradients back into vertices; :mod:`.articulation` turns an arm
about its shoulder, the one pose freedom the inverse fit needs.
"""

from jaxbody.deformation.gradients import deformation_gradients, deformation_gradients_batch, facet_frames
from jaxbody.deformation.vertex_solve import VertexSolver, make_solver, solve_displacements, vertices_from_deformations

__all__ = ["facet_frames", "deformation_gradients", "deformation_gradients_batch", "VertexSolver", "make_solver",
           "solve_displacements", "vertices_from_deformations"]
