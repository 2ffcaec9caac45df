"""Carrying bodies from one mesh topology to another through a fixed surface correspondence.

A registration lays a body of topology A (Anny's) onto a body of topology B
(SPRING's). Every B vertex is then stored as a place on A's surface: the A
triangle closest to it, the barycentric weights of its foot on that triangle,
and the offset from the foot to the vertex in the triangle's own frame (edge,
in-plane normal to the edge, face normal). Any A body evaluated at those
places is a B body whose vertex i means the same point on every body, so a
whole A population moves to topology B at once.

The offset is stored in the triangle's frame (not as a length along a
normal) so that carrying the registered body itself gives B's vertices back
exactly, and an offset turns and stretches with its triangle as the body
changes shape.

A correspondence may have several layers (from different registrations)
blended per target vertex: where one registration is trustworthy only on
part of the body (a conformed one crushes a limb the model could not pose),
each vertex takes a smooth share of each (:func:`blend`).
"""

from __future__ import annotations

from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from jaxbody.data.container import read_container, write_container
from jaxbody.data.surface import closest_surface_points
from jaxbody.errors import FileFormatError

__all__ = ["Correspondence", "surface_correspondence", "blend", "carry_bodies", "save_correspondence",
           "read_correspondence"]

FORMAT = "jaxbody.Correspondence"
FORMAT_VERSION = 1
_ARRAYS = ("corners", "weights", "offsets", "shares")


class Correspondence(eqx.Module):
    """Each target vertex as a place on the source surface, in L blended layers.

    Attributes:
        corners: (L, P, 3) int32, the source vertices of the triangle each target vertex hangs from.
        weights: (L, P, 3) float32, barycentric weights of the foot on that triangle.
        offsets: (L, P, 3) float32 metres, foot to target vertex in the triangle's frame.
        shares: (L, P) float32, each layer's share of each target vertex (summing to 1 over L).
        n_source_vertices: the source topology's vertex count.
    """

    corners: Int[Array, "L P 3"]
    weights: Float[Array, "L P 3"]
    offsets: Float[Array, "L P 3"]
    shares: Float[Array, "L P"]
    n_source_vertices: int = eqx.field(static=True)

    @property
    def n_target_vertices(self) -> int:
        return int(self.corners.shape[1])


def _frames(tri):
    """(..., 3, 3) orthonormal frames (rows: edge, in-plane, normal) of triangles (..., 3 corners, 3)."""
    e1 = tri[..., 1, :] - tri[..., 0, :]
    n = jnp.cross(e1, tri[..., 2, :] - tri[..., 0, :])
    e1 = e1 / jnp.maximum(jnp.linalg.norm(e1, axis=-1, keepdims=True), 1e-12)
    n = n / jnp.maximum(jnp.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    return jnp.stack([e1, jnp.cross(n, e1), n], axis=-2)


def surface_correspondence(
    points: Float[np.ndarray, "P 3"], vertices: Float[np.ndarray, "V 3"], faces: Int[np.ndarray, "F 3"],
    *, normals: Float[np.ndarray, "P 3"] | None = None,
) -> Correspondence:
    """Where each point (a target vertex, metres) hangs from the source surface ``vertices``/``faces``.

    ``vertices`` must lie on the target body (a registration of it, same
    units and frame). ``faces`` are the source triangles a point may hang from
    (the outer surface, without inner parts). With ``normals`` (the target
    surface's normal at each point), a point only hangs from a triangle facing
    its way (:func:`jaxbody.data.surface.closest_surface_points`),
    so a thin part's far side is not taken for its near one. One layer.
    """
    points = np.asarray(points, np.float64)
    vertices = np.asarray(vertices, np.float64)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"source vertices must have shape (V, 3), got {vertices.shape}")
    if not (np.all(np.isfinite(points)) and np.all(np.isfinite(vertices))):
        raise ValueError("points and source vertices must be finite")
    corners, weights, _ = closest_surface_points(points, vertices, faces, normals=normals)
    tri = vertices[corners]
    foot = np.einsum("pk,pkd->pd", weights, tri)
    offsets = np.einsum("pij,pj->pi", np.asarray(_frames(jnp.asarray(tri))), points - foot)
    return Correspondence(corners=jnp.asarray(corners[None], jnp.int32),
                          weights=jnp.asarray(weights[None], jnp.float32),
                          offsets=jnp.asarray(offsets[None], jnp.float32),
                          shares=jnp.ones((1, len(points)), jnp.float32), n_source_vertices=len(vertices))


def blend(layers: list[Correspondence], shares: Float[np.ndarray, "L P"]) -> Correspondence:
    """One correspondence from single-layer ones, target vertex p taking ``shares[l, p]`` of layer l.

    Every layer must carry its registered body onto the same target mesh, so
    the blend carries it there too; shares must be in [0, 1] and sum to 1 per vertex.
    """
    shares = np.asarray(shares, np.float64)
    if not layers or any(c.corners.shape[0] != 1 for c in layers):
        raise ValueError("blend takes a list of single-layer correspondences")
    if len({(c.n_source_vertices, c.n_target_vertices) for c in layers}) != 1:
        raise ValueError("the layers must join the same two topologies")
    if shares.shape != (len(layers), layers[0].n_target_vertices):
        raise ValueError(f"shares must have shape ({len(layers)}, {layers[0].n_target_vertices}), got {shares.shape}")
    if shares.min() < 0 or np.abs(shares.sum(0) - 1).max() > 1e-5:
        raise ValueError("shares must be non-negative and sum to 1 over the layers at every target vertex")
    cat = lambda f: jnp.concatenate([getattr(c, f) for c in layers])  # noqa: E731
    return Correspondence(corners=cat("corners"), weights=cat("weights"), offsets=cat("offsets"),
                          shares=jnp.asarray(shares, jnp.float32), n_source_vertices=layers[0].n_source_vertices)


@jax.jit
def carry_bodies(correspondence: Correspondence, vertices: Float[Array, "*N V 3"]) -> Float[Array, "*N P 3"]:
    """Source-topology bodies (``*N, V, 3`` metres) as target-topology bodies (``*N, P, 3`` metres).

    Pure and jit-compiled; a leading batch of any shape is carried at once.
    """
    c = correspondence
    if vertices.shape[-2:] != (c.n_source_vertices, 3):
        raise ValueError(f"bodies must have shape (..., {c.n_source_vertices}, 3) for this correspondence, "
                         f"got {vertices.shape}")
    tri = vertices[..., c.corners, :]  # (*N, L, P, 3, 3)
    foot = jnp.einsum("lpk,...lpkd->...lpd", c.weights, tri)
    placed = foot + jnp.einsum("...lpij,lpi->...lpj", _frames(tri), c.offsets)
    return jnp.einsum("lp,...lpd->...pd", c.shares, placed)


def save_correspondence(correspondence: Correspondence, path: str | Path, *, meta: dict | None = None) -> Path:
    """Write a correspondence as one container file (.npz, checksummed), atomically."""
    arrays = {f: np.asarray(getattr(correspondence, f)) for f in _ARRAYS}
    write_container(path, FORMAT, FORMAT_VERSION, dict(n_source_vertices=correspondence.n_source_vertices,
                                                       meta=dict(meta or {})), arrays, compress=True)
    return Path(path)


def read_correspondence(path: str | Path) -> Correspondence:
    """Load a correspondence written by :func:`save_correspondence` (checksum, shapes and values checked)."""
    remedy = "derive it again (tools/derive_spring_correspondence.py)"
    header, a = read_container(path, FORMAT, FORMAT_VERSION, required=_ARRAYS, remedy=remedy)
    n_src = header.get("n_source_vertices")
    layers, p = a["corners"].shape[:2] if a["corners"].ndim == 3 else (0, 0)
    ok = (isinstance(n_src, int) and n_src > 0 and a["corners"].shape == (layers, p, 3) and layers > 0
          and a["weights"].shape == (layers, p, 3) and a["offsets"].shape == (layers, p, 3)
          and a["shares"].shape == (layers, p) and np.issubdtype(a["corners"].dtype, np.integer)
          and a["corners"].min() >= 0 and a["corners"].max() < n_src
          and all(np.all(np.isfinite(a[k])) for k in ("weights", "offsets", "shares")))
    if not ok:
        raise FileFormatError(f"{path} holds inconsistent correspondence arrays: {remedy}")
    return Correspondence(corners=jnp.asarray(a["corners"], jnp.int32), weights=jnp.asarray(a["weights"], jnp.float32),
                          offsets=jnp.asarray(a["offsets"], jnp.float32), shares=jnp.asarray(a["shares"], jnp.float32),
                          n_source_vertices=n_src)
