"""The extended measurement sheet: 21 measurements beyond the 19, named after ISO 8559-1, on Anny's topology.

The 19 of Table 1 are fixed paths carried from the SPRING release; a tailor's
sheet has more. Each measurement here is found on the body itself from its
joints (:mod:`jaxbody.data.rig`) and surface, in the standing training pose:

- a **girth** is a tape around a section: the perimeter of the convex hull of
  the body part's cross-section by a plane (:mod:`jaxbody.measurements.section`), the plane
  horizontal (torso, head) or across the limb's axis (arm, leg), at a level
  set by the joints or found as the largest or smallest section of a range
  (bust, waist, hip, calf, ankle, ...);
- a **height** is a landmark's height above the lowest point of the body (the
  floor); a **length** is a straight distance between landmarks (shoulder
  width, arm length) or a polyline along the body's midline profile (back and
  front waist lengths).

The body parts are from Anny's skinning weights (a vertex mostly moved by a part's bones). Limbs are
measured on the right side (-x), as ISO 8559-1 asks. No real person's values
of these 21 are known to jaxbody (the release's tables hold the 19): they are
checked on meshes of known answer and against the 19 where they overlap
(``docs/measurement_sheet.md``), not against people. :func:`measure_extended`
is jit- and vmap-able; lengths come out in
millimetres. The rules are a first version: a largest or smallest girth of
a range may fall on the range's end where the body has no bulge or hollow
there (a thin body's calf, a tall one's bust at the armpits).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxbody.measurements.section import section_girth, section_points

__all__ = ["EXTENDED", "EXTENDED_NAMES", "GIRTH_PARTS", "measure_extended",
           "part_edges", "sheet_geometry"]

#: name -> (what it is, ISO 8559-1 term it follows)
EXTENDED: dict[str, tuple[str, str]] = {
    "bust_girth": ("largest horizontal torso girth between 6 and 22 cm below the shoulder joints (at 1.70 m; "
                   "every offset scales with the body's height)", "bust girth"),
    "underbust_girth": ("horizontal torso girth under the fold below the bust (where the girth falls most, "
                        "within 15 cm below it; on a flat chest, wherever it falls most)", "underbust girth"),
    "waist_girth": ("smallest horizontal torso girth between the hips and the bust", "waist girth"),
    "high_hip_girth": ("horizontal girth midway between the waist and the hip levels", "high hip girth"),
    "hip_girth": ("largest horizontal girth of torso and legs from the crotch to 10 cm above the hip joints",
                  "hip girth"),
    "neck_base_girth": ("neck girth across the neck's axis 2 cm above its base joint (the base flares: 1 cm lower "
                        "reads 5 to 10 % more)", "neck base girth"),
    "head_girth": ("largest horizontal head girth from the eyes to 8 cm above them", "head girth"),
    "elbow_girth": ("right arm girth across the forearm's axis at the elbow joint", "elbow girth"),
    "forearm_girth": ("largest right forearm girth across its axis, 10 to 50 % down from the elbow",
                      "forearm girth"),
    "mid_thigh_girth": ("right thigh girth across its axis midway from hip to knee joint", "mid-thigh girth"),
    "calf_girth": ("largest right lower-leg girth across its axis, 25 to 65 % down from the knee (below the "
                   "knee's own bulge)", "calf girth"),
    "ankle_girth": ("smallest right lower-leg girth across its axis, 70 to 92 % down from the knee",
                    "minimum leg girth"),
    "crotch_height": ("height of the crotch (the lowest midline point of the pelvis, between the legs)",
                      "crotch height"),
    "knee_height": ("height of the right knee joint", "knee height"),
    "waist_height": ("height of the waist girth's level", "waist height"),
    "cervical_height": ("height of the neck's base joint (ISO's cervicale is the surface point behind it)",
                        "cervical height"),
    "shoulder_width": ("horizontal distance between the tops of the two shoulders (above the shoulder joints)",
                       "shoulder width"),
    "arm_length": ("right shoulder top to elbow joint to wrist joint", "arm length"),
    "upper_arm_length": ("right shoulder top to elbow joint", "upper arm length"),
    "back_length": ("along the back's midline profile from the neck's base joint's level to the waist level",
                    "back waist length"),
    "front_length": ("along the front's midline profile from the clavicles' level to the waist level",
                     "front waist length"),
}
EXTENDED_NAMES: tuple[str, ...] = tuple(EXTENDED)
_LEVELS = 17  # levels tried in a range for a largest or smallest girth
_MIDLINE = 0.008  # m: how far from the body's midline a crotch vertex may lie
_FRONT = jnp.array([0.0, -1.0, 0.0])  # the body faces -y


@functools.lru_cache(maxsize=1)
def part_edges() -> dict[str, np.ndarray]:
    """Each part's edges (both ends on it, by Anny's skinning weights) from the rig and Anny's faces, and
    ``pelvis``, the vertices mostly on the torso's bones (where the crotch is sought: not the inner thighs, which
    meet on heavy bodies)."""
    from jaxbody.data.faces import topology_faces
    from jaxbody.data.rig import load_rig

    rig = load_rig()
    faces = topology_faces("anny")
    joints, weights = np.asarray(rig.skin_joints), np.asarray(rig.skin_weights)

    def below(label):
        out = {rig.index(label)}
        for c, p in enumerate(rig.parents):
            if p in out:
                out.add(c)
        return out

    def share(bones):
        return np.where(np.isin(joints, list(bones)), weights, 0.0).sum(1)

    torso = {rig.index(b) for b in ("root", "pelvis.L", "pelvis.R", "spine01", "spine02", "spine03", "spine04",
                                    "spine05", "clavicle.L", "clavicle.R")}
    arms = share(below("upperarm01.L") | below("upperarm01.R")) > 0.5
    legs = share(below("upperleg01.L") | below("upperleg01.R")) > 0.5
    neck = {rig.index(b) for b in ("neck01", "neck02", "neck03")}
    head = share(neck | {rig.index("head"), rig.index("eye.L"), rig.index("eye.R")}) > 0.5
    # A section is of what a tape goes round: the torso is all but the arms, legs, neck and head (the chest's
    # sides and the breasts move with the shoulders and spine alike); the limbs are each the right one alone,
    # as a plane across a limb's axis would cut the body elsewhere too.
    on = {"torso": ~arms & ~legs & ~head, "hips": ~arms & ~head, "midline": ~arms,
          # The neck's base blends into the shoulders: every vertex the neck's bones move at all.
          "neck": share(neck) > 0.1, "head": share({rig.index("head")}) > 0.5,
          "arm": share(below("lowerarm01.R") | {rig.index("upperarm02.R")}) > 0.5,
          "leg": share(below("upperleg01.R")) > 0.5}
    edges = np.unique(np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), 1), axis=0)
    out = {name: edges[m[edges[:, 0]] & m[edges[:, 1]]].astype(np.int32) for name, m in on.items()}
    out["pelvis"], out["torso_vertices"] = share(torso) > 0.5, on["torso"]
    return out


def _levels(lo, hi):
    return lo + (hi - lo) * jnp.linspace(0.0, 1.0, _LEVELS)


def _horizontal(v, edges, zs):
    up = jnp.array([0.0, 0.0, 1.0])
    return jax.vmap(lambda z: section_girth(v, edges, jnp.array([0.0, 0.0, 1.0]) * z, up))(zs)


def _across(v, edges, start, end, ts):
    axis = end - start
    return jax.vmap(lambda t: section_girth(v, edges, start + t * axis, axis))(ts)


def _profile(v, edges, x0, zs, side):
    """The torso's midline profile at each level: the y of its front (side -1) or back (+1), where its horizontal
    section crosses within 2 cm of the midline (a tape down the centre bridges a hollow there)."""
    up = jnp.array([0.0, 0.0, 1.0])

    def one(z):
        points, valid, overflow = section_points(v, edges, z * up, up)
        near = valid & (jnp.abs(points[:, 0] - x0) < 0.02)
        return jnp.where(overflow, jnp.nan, side * jnp.max(jnp.where(near, side * points[:, 1], -jnp.inf)))

    return jax.vmap(one)(zs)


def _profile_length(v, edges, x0, z_top, z_bottom, side):
    zs = _levels(z_bottom, z_top)
    y = _profile(v, edges, x0, zs, side)
    return jnp.where(jnp.all(jnp.isfinite(y)), jnp.sum(jnp.sqrt(jnp.diff(zs) ** 2 + jnp.diff(y) ** 2)), jnp.nan)


def _shoulder_top(v, joint):
    """The highest vertex within 3 cm (horizontally) of the point above a shoulder joint."""
    near = jnp.linalg.norm(v[:, :2] - joint[:2], axis=1) < 0.03
    return v[jnp.argmax(jnp.where(near, v[:, 2], -jnp.inf))]


#: Each girth's body part (the part whose edges its plane cuts), in EXTENDED_NAMES order.
GIRTH_PARTS = ("torso", "torso", "torso", "hips", "hips", "neck", "head", "arm", "arm", "leg", "leg", "leg")


def _sheet(rig, parts, v):
    """(21,) metres, the 12 girths' planes (12, 2, 3: origin, normal) and the 9 lengths' ends (9, 2, 3)."""
    from jaxbody.data.rig import regress_joints

    j = regress_joints(rig, v)
    at = lambda name: j[rig.index(name)]  # noqa: E731
    both = lambda name, k: (at(f"{name}.L")[k] + at(f"{name}.R")[k]) / 2  # noqa: E731
    floor = jnp.min(v[:, 2])
    s = (jnp.max(v[:, 2]) - floor) / 1.70  # offsets below are an adult's of 1.70 m, scaled to this body
    torso_x = jnp.where(parts["torso_vertices"], v[:, 0], jnp.nan)
    x0 = (jnp.nanmin(torso_x) + jnp.nanmax(torso_x)) / 2  # the midline: the torso's own centre, not a joint's
    z_arm, z_hip, z_knee, z_eye = both("upperarm01", 2), both("upperleg01", 2), both("lowerleg01", 2), both("eye", 2)
    midline = (jnp.abs(v[:, 0] - x0) < _MIDLINE) & parts["pelvis"]
    crotch = jnp.min(jnp.where(midline & (v[:, 2] > z_knee + 0.05 * s), v[:, 2], jnp.inf))

    def extreme(girths, zs, largest):
        k = jnp.argmax(jnp.where(jnp.isnan(girths), -jnp.inf, girths)) if largest else \
            jnp.argmin(jnp.where(jnp.isnan(girths), jnp.inf, girths))
        return girths[k], zs[k]

    zs = _levels(z_arm - 0.22 * s, z_arm - 0.06 * s)
    bust, z_bust = extreme(_horizontal(v, parts["torso"], zs), zs, True)
    zs = _levels(z_bust - 0.15 * s, z_bust - 0.02 * s)
    below = _horizontal(v, parts["torso"], zs)
    # The fold under the bust: where the girth falls most from one level to the next going down.
    k = jnp.argmax(jnp.nan_to_num(below[1:] - below[:-1], nan=-jnp.inf))
    underbust, z_under = below[k], zs[k]
    zs = _levels(z_hip + 0.10 * s, z_bust - 0.08 * s)
    waist, z_waist = extreme(_horizontal(v, parts["torso"], zs), zs, False)
    zs = _levels(crotch + 0.01 * s, z_hip + 0.10 * s)
    hip, z_hipg = extreme(_horizontal(v, parts["hips"], zs), zs, True)
    z_high = (z_waist + z_hipg) / 2
    high_hip = _horizontal(v, parts["hips"], z_high[None])[0]
    neck_axis = at("head") - at("neck01")
    neck_base = at("neck01") + 0.02 * s * neck_axis / jnp.linalg.norm(neck_axis)
    neck = section_girth(v, parts["neck"], neck_base, neck_axis)
    zs = _levels(z_eye, z_eye + 0.08 * s)
    head, z_head = extreme(_horizontal(v, parts["head"], zs), zs, True)
    elbow, wrist = at("lowerarm01.R"), at("wrist.R")
    elbow_girth = section_girth(v, parts["arm"], elbow, wrist - elbow)
    ts = jnp.linspace(0.1, 0.5, _LEVELS)
    forearm, t_fore = extreme(_across(v, parts["arm"], elbow, wrist, ts), ts, True)
    hip_j, knee, ankle = at("upperleg01.R"), at("lowerleg01.R"), at("foot.R")
    thigh = section_girth(v, parts["leg"], (hip_j + knee) / 2, knee - hip_j)
    ts = jnp.linspace(0.25, 0.65, _LEVELS)  # below the knee's own bulge
    calf, t_calf = extreme(_across(v, parts["leg"], knee, ankle, ts), ts, True)
    ts = jnp.linspace(0.7, 0.92, _LEVELS)
    ankle_girth, t_ankle = extreme(_across(v, parts["leg"], knee, ankle, ts), ts, False)
    top_l, top_r = _shoulder_top(v, at("upperarm01.L")), _shoulder_top(v, at("upperarm01.R"))
    upper_arm = jnp.linalg.norm(top_r - elbow)
    z_clavicle = both("clavicle", 2)
    metres = jnp.stack([
        bust, underbust, waist, high_hip, hip, neck, head, elbow_girth, forearm, thigh, calf, ankle_girth,
        crotch - floor, knee[2] - floor, z_waist - floor, at("neck01")[2] - floor,
        jnp.linalg.norm((top_l - top_r)[:2]), upper_arm + jnp.linalg.norm(wrist - elbow), upper_arm,
        _profile_length(v, parts["midline"], x0, at("neck01")[2], z_waist, 1.0),
        _profile_length(v, parts["midline"], x0, z_clavicle, z_waist, -1.0)])
    up = jnp.array([0.0, 0.0, 1.0])
    level = lambda z: jnp.stack([jnp.array([x0, 0.0, 0.0]) + z * up, up])  # noqa: E731
    planes = jnp.stack([level(z_bust), level(z_under), level(z_waist), level(z_high), level(z_hipg),
                        jnp.stack([neck_base, neck_axis]), level(z_head), jnp.stack([elbow, wrist - elbow]),
                        jnp.stack([elbow + t_fore * (wrist - elbow), wrist - elbow]),
                        jnp.stack([(hip_j + knee) / 2, knee - hip_j]),
                        jnp.stack([knee + t_calf * (ankle - knee), ankle - knee]),
                        jnp.stack([knee + t_ankle * (ankle - knee), ankle - knee])])
    ground = lambda p: jnp.stack([p, p.at[2].set(floor)])  # noqa: E731
    mid = lambda z: jnp.array([x0, 0.0, z])  # noqa: E731
    ends = jnp.stack([ground(mid(crotch)), ground(knee), ground(mid(z_waist)), ground(at("neck01")),
                      jnp.stack([top_l, top_r]), jnp.stack([top_r, wrist]), jnp.stack([top_r, elbow]),
                      jnp.stack([mid(at("neck01")[2]), mid(z_waist)]), jnp.stack([mid(z_clavicle), mid(z_waist)])])
    return metres, planes, ends


@jax.jit
def _measure(rig, parts, v):
    return 1000.0 * _sheet(rig, parts, v)[0]


def _arguments():
    from jaxbody.data.rig import load_rig  # read here, never under a trace: its arrays stay concrete

    return load_rig(), {k: jnp.asarray(e) for k, e in part_edges().items()}


def measure_extended(vertices: Float[Array, "V 3"]) -> Float[Array, "21"]:
    """The 21 measurements of EXTENDED_NAMES (mm) of a body on Anny's topology ((V, 3) metres, Z up, the
    standing training pose); a batch (B, V, 3) gives (B, 21). jit- and vmap-able."""
    if isinstance(vertices, jax.core.Tracer):  # under jit / vmap / grad: measured as given
        return _measure(*_arguments(), vertices)
    v = np.asarray(vertices, np.float64)
    rig, parts = _arguments()
    if v.ndim not in (2, 3) or v.shape[-2:] != (rig.n_vertices, 3):
        raise ValueError(f"the sheet is measured on Anny's topology: ({rig.n_vertices}, 3) vertices or a batch of "
                         f"them, got shape {tuple(v.shape)}")
    if not np.isfinite(v).all():
        raise ValueError("the body has vertices that are not finite numbers (NaN or infinite)")
    tall = np.ptp(v[..., 2], axis=-1)
    if np.any((tall < 0.4) | (tall > 2.8)):
        raise ValueError(f"a body {float(np.max(tall)):.3g} units tall: the sheet measures a standing body in "
                         "metres, Z up (as jaxbody writes one)")
    # Scanner coordinates lose millimetres in float32: moved near the origin in float64 first (the sheet is
    # translation-invariant).
    v = v - v.mean(axis=-2, keepdims=True)
    one = lambda b: _measure(rig, parts, jnp.asarray(b, jnp.float32))  # noqa: E731
    # A batch body by body: one compiled program for any batch size (vmap of the sections is no faster here).
    return jnp.stack([one(b) for b in v]) if v.ndim == 3 else one(v)


def sheet_geometry(vertices: Float[np.ndarray, "V 3"]) -> tuple[np.ndarray, np.ndarray]:
    """Where each measurement of one body lies, for pictures and checks: the 12 girths' planes ((12, 2, 3): a
    point and the normal, metres) and the 9 lengths' end points ((9, 2, 3); a height's lower end is on the floor).
    Not jit-able (it returns numpy)."""
    _, planes, ends = jax.jit(_sheet)(*_arguments(), jnp.asarray(vertices, jnp.float32))
    return np.asarray(planes), np.asarray(ends)
