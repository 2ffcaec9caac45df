"""Deformation, the third stage: how one body's shape becomes another's.

Per-facet deformation gradients (Sumner and Popovic 2004, :mod:`.gradients`)
say how each triangle of a body differs from the template's; the vertex solve
(:mod:`.vertex_solve`, a conjugate-gradient solve in ``jax.scipy``) turns
deformation gradients back into vertices; :mod:`.articulation` turns a limb
about its joint ring (the inverse fit's pose freedom on a topology without
Anny's skeleton, :mod:`jaxbody.inverse.skeleton`); :mod:`.skinning`
and :mod:`.named_poses` pose a finished body with Anny's skeleton
(:mod:`jaxbody.data.rig`) for writing it.
"""

from jaxbody.lazy import exports

__getattr__, __dir__, __all__ = exports(__name__, {
    "deformation_gradients": ".gradients",
    "deformation_gradients_batch": ".gradients",
    "facet_frames": ".gradients",
    "VertexSolver": ".vertex_solve",
    "make_solver": ".vertex_solve",
    "solve_displacements": ".vertex_solve",
    "vertices_from_deformations": ".vertex_solve",
    "skin": ".skinning",
    "world_pose": ".skinning",
    "posed": ".named_poses",
    "pose_rotations": ".named_poses",
    "POSES": ".pose_names",
})
