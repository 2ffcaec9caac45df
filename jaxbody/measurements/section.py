"""A tape round a body part: the convex-hull perimeter of where a mesh's edges cross a plane.

A tape measure laid round a body bridges its hollows, so a girth is the
perimeter of the convex hull of the section, not the length of the section's
own outline. :func:`section_points` finds the crossings (a fixed number kept,
so the shapes are static under jit), :func:`hull_perimeter` takes the
perimeter by Cauchy's formula (the integral of the support function over the
directions: no sorting, no data-dependent control flow). Both are jit- and
vmap-able; metres in and out.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

__all__ = ["hull_perimeter", "section_points", "section_girth", "SECTION_POINTS"]

_DIRECTIONS = 256  # Cauchy-formula quadrature of a hull's perimeter
SECTION_POINTS = 1024  # crossings a section keeps (an adult's hip section crosses about 400 edges)


def hull_perimeter(points: Float[Array, "N 2"], valid: Bool[Array, " N"]) -> Float[Array, ""]:
    """Perimeter of the convex hull of the valid points (Cauchy: the mean width times pi), as a tape sees it."""
    theta = jnp.linspace(0.0, 2 * jnp.pi, _DIRECTIONS, endpoint=False)
    proj = points[:, :1] * jnp.cos(theta) + points[:, 1:] * jnp.sin(theta)
    support = jnp.max(jnp.where(valid[:, None], proj, -jnp.inf), axis=0)
    return jnp.where(jnp.any(valid), jnp.sum(support) * (2 * jnp.pi / _DIRECTIONS), jnp.nan)


def _plane_basis(normal):
    n = normal / jnp.linalg.norm(normal)
    helper = jnp.where(jnp.abs(n[0]) < 0.9, jnp.array([1.0, 0.0, 0.0]), jnp.array([0.0, 1.0, 0.0]))
    u = jnp.cross(n, helper)
    u = u / jnp.linalg.norm(u)
    return n, jnp.stack([u, jnp.cross(n, u)])


def section_points(vertices: Float[Array, "V 3"], edges: Int[Array, "E 2"], origin: Float[Array, "3"],
                   normal: Float[Array, "3"]) -> tuple[Float[Array, "N 3"], Bool[Array, " N"], Bool[Array, ""]]:
    """Where the edges cross the plane through ``origin`` across ``normal``: (N, 3) points, which are valid, and
    whether the section had more crossings than it keeps."""
    n = normal / jnp.linalg.norm(normal)
    d = (vertices - origin) @ n
    d0, d1 = d[edges[:, 0]], d[edges[:, 1]]
    crossing = d0 * d1 < 0
    idx = jnp.nonzero(crossing, size=SECTION_POINTS, fill_value=0)[0]
    valid = jnp.arange(SECTION_POINTS) < jnp.sum(crossing)
    a, b = vertices[edges[idx, 0]], vertices[edges[idx, 1]]
    t = (d0[idx] / jnp.where(valid, d0[idx] - d1[idx], 1.0))[:, None]
    return a + t * (b - a), valid, jnp.sum(crossing) > SECTION_POINTS


def section_girth(vertices: Float[Array, "V 3"], edges: Int[Array, "E 2"], origin: Float[Array, "3"],
                  normal: Float[Array, "3"]) -> Float[Array, ""]:
    """The tape girth (metres) of the section of the mesh's ``edges`` by the plane through ``origin`` across
    ``normal``: the convex hull perimeter of where the edges cross it (NaN where none does, or too many)."""
    points, valid, overflow = section_points(vertices, edges, origin, normal)
    _, basis = _plane_basis(normal)
    return jnp.where(overflow, jnp.nan, hull_perimeter(points @ basis.T, valid))
