"""Offscreen rendering of body meshes to images, with no display or GPU.

A small z-buffered rasterizer in numpy: every face is sampled on a barycentric
grid and splatted into the image, nearest sample wins. It is meant for figures
and contact sheets (a few hundred pixels tall), not for photorealism.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float, Int

__all__ = ["labelled", "render", "contact_sheet"]


def _view_matrix(azimuth_deg: float) -> np.ndarray:
    """Rotation taking world (Z up, -Y front) to camera (x right, y up, z to viewer)."""
    a = np.deg2rad(azimuth_deg)
    # Rotate about Z so that azimuth 0 looks at the body's front (-Y).
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    to_cam = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], dtype=float)
    return to_cam @ rz


def render(
    vertices: Float[np.ndarray, "V 3"],
    faces: Int[np.ndarray, "F 3"],
    *,
    height_px: int = 480,
    azimuth_deg: float = 0.0,
    vertex_colors: Float[np.ndarray, "V 3"] | None = None,
    extent: tuple[float, float, float, float] | None = None,
    background: tuple[int, int, int] = (255, 255, 255),
    samples_per_edge: int | None = None,
) -> np.ndarray:
    """Render a mesh orthographically to an (H, W, 3) uint8 image.

    Args:
        vertices: (V, 3) positions in metres, Z up, the body facing -Y.
        faces: (F, 3) triangle indices.
        height_px: image height in pixels; the width follows the extent.
        azimuth_deg: rotation of the camera about the vertical axis (0 = front).
        vertex_colors: optional (V, 3) colours in [0, 1]; grey otherwise.
        extent: (xmin, xmax, ymin, ymax) of the view in camera metres; by default
            the mesh's bounding box with a 5 % margin.
        samples_per_edge: the barycentric grid of every face (samples along an
            edge); by default each face's own, about two samples per pixel along
            its longest edge (2 to 24).
    """
    v = np.asarray(vertices, dtype=np.float64) @ _view_matrix(azimuth_deg).T
    faces = np.asarray(faces)
    if extent is None:
        lo, hi = v[:, :2].min(0), v[:, :2].max(0)
        pad = 0.05 * (hi - lo).max()
        extent = (lo[0] - pad, hi[0] + pad, lo[1] - pad, hi[1] + pad)
    xmin, xmax, ymin, ymax = extent
    scale = height_px / (ymax - ymin)
    width_px = max(1, int(round((xmax - xmin) * scale)))

    tri = v[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True) + 1e-20
    light = np.array([0.3, 0.5, 0.8])
    light /= np.linalg.norm(light)
    shade = 0.25 + 0.75 * np.abs(normal @ light)

    # Each face sampled on a barycentric grid fine enough that its longest edge gets about two samples per pixel
    # (or samples_per_edge on every face): faces grouped by their grid, so a few long faces do not make every
    # face's grid as fine as theirs.
    if samples_per_edge is None:
        edges = np.linalg.norm(tri[:, [1, 2, 0], :2] - tri[:, :, :2], axis=2).max(1) * scale
        per_face = np.clip(np.ceil(2 * edges), 2, 24).astype(np.int64)
    else:
        per_face = np.full(len(faces), int(samples_per_edge))
    colors = np.full((len(faces), 3, 3), 0.78) if vertex_colors is None else np.asarray(vertex_colors)[faces]
    pts, color = [], []
    for n in np.unique(per_face):
        group = np.nonzero(per_face == n)[0]
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = i + j <= n
        bary = np.stack([i[keep], j[keep], n - i[keep] - j[keep]], axis=1) / n
        pts.append(np.einsum("sk,fkd->fsd", bary, tri[group]).reshape(-1, 3))
        color.append((np.einsum("sk,fkd->fsd", bary, colors[group]) * shade[group, None, None]).reshape(-1, 3))
    pts, color = np.concatenate(pts), np.concatenate(color)

    px = ((pts[:, 0] - xmin) * scale).astype(np.int64)
    py = ((ymax - pts[:, 1]) * scale).astype(np.int64)
    inside = (px >= 0) & (px < width_px) & (py >= 0) & (py < height_px)
    px, py, depth, color = px[inside], py[inside], pts[inside, 2], color[inside]
    flat = py * width_px + px
    # Nearest sample per pixel: sort by pixel then by depth towards the viewer.
    order = np.lexsort((-depth, flat))
    flat, color = flat[order], color[order]
    first = np.ones(len(flat), dtype=bool)
    first[1:] = flat[1:] != flat[:-1]
    image = np.empty((height_px * width_px, 3), dtype=np.uint8)
    image[:] = background
    image[flat[first]] = np.clip(color[first] * 255, 0, 255).astype(np.uint8)
    return image.reshape(height_px, width_px, 3)


def contact_sheet(images: list[np.ndarray], background: tuple[int, int, int] = (255, 255, 255)) -> np.ndarray:
    """Place images side by side, bottom-aligned, in one (H, W, 3) uint8 image."""
    h = max(im.shape[0] for im in images)
    padded = []
    for im in images:
        top = np.empty((h - im.shape[0], im.shape[1], 3), dtype=np.uint8)
        top[:] = background
        padded.append(np.concatenate([top, im], axis=0))
    return np.concatenate(padded, axis=1)


def labelled(image: np.ndarray, text: str, background: tuple[int, int, int] = (255, 255, 255)) -> np.ndarray:
    """The image with ``text`` written in a strip below it (PIL's default font), (H + strip, W, 3) uint8."""
    from PIL import Image, ImageDraw

    strip = 16 * (text.count("\n") + 1) + 8
    canvas = Image.new("RGB", (image.shape[1], image.shape[0] + strip), background)
    canvas.paste(Image.fromarray(image), (0, 0))
    ImageDraw.Draw(canvas).multiline_text((4, image.shape[0] + 4), text, fill=(40, 40, 40), spacing=4)
    return np.asarray(canvas)
