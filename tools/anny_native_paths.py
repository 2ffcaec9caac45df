"""Anny's own measurement paths, where the release's cannot be carried onto Anny.

Used by ``tools/derive_anny_definition.py`` for the wrist loop and the two
sleeve lengths (the registration of the release's mean mesh is loosest on the
arms and hands; see ``docs/definition_transfer.md``). Each path is placed on
the average adult female Anny body (all sliders 0.5, age 40, no local
change), in the dataset frame (metres, Z up, feet at z = 0, the body facing
-Y, its left side at +x), from Anny's skeleton and the surface, following the
SizeUSA / CAESAR measurement guide the release's control points follow:

- neck_shoulder_elbow_wrist: back neck point (cervicale) over the shoulder
  point, down the outside of the arm past the elbow to the wrist.
- shoulder_to_midhand: shoulder point down the outside of the arm to the wrist.
- wrist: loop around the left wrist, perpendicular to the forearm.

:func:`derive` places every one of the 19 this way (the previous shipped
definition); the derivation keeps only those three.
"""

from __future__ import annotations

import numpy as np

from jaxbody.data.mesh_graph import closed_surface
from jaxbody.measurements.definition import MeasurementDefinition
from jaxbody.measurements.names import MEASUREMENT_NAMES

UP = np.array([0.0, 0.0, 1.0])
FRONT = np.array([0.0, -1.0, 0.0])
LEFT = np.array([1.0, 0.0, 0.0])


class Surface:
    """A triangle surface with its unique edges, for plane sections."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        self.v = np.asarray(vertices, dtype=np.float64)
        self.f = np.asarray(faces, dtype=np.int64)
        e = np.sort(np.concatenate([self.f[:, [0, 1]], self.f[:, [1, 2]], self.f[:, [2, 0]]]), axis=1)
        self.edges, inv = np.unique(e, axis=0, return_inverse=True)
        self.face_edges = inv.reshape(3, -1).T  # (F, 3) edge ids of each face

    def section(self, point, normal):
        """Loops and chains where the plane (point, normal) cuts the surface.

        Returns a list of (edges (k, 2), t (k,), closed): point i lies at
        (1 - t_i) v[a_i] + t_i v[b_i].
        """
        n = np.asarray(normal, float) / np.linalg.norm(normal)
        d = (self.v - point) @ n
        d = np.where(d == 0, 1e-9, d)  # vertices on the plane count as above it
        a, b = self.edges[:, 0], self.edges[:, 1]
        crossed = np.sign(d[a]) != np.sign(d[b])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(crossed, d[a] / np.where(crossed, d[a] - d[b], 1.0), 0.0)
        fe = self.face_edges
        fc = crossed[fe]
        faces = np.nonzero(fc.sum(1) == 2)[0]
        pairs = np.array([fe[i][fc[i]] for i in faces]).reshape(-1, 2)
        nbr: dict[int, list[int]] = {}
        for p, q in pairs:
            nbr.setdefault(int(p), []).append(int(q))
            nbr.setdefault(int(q), []).append(int(p))
        seen: set[int] = set()
        out = []
        starts = [k for k, v in nbr.items() if len(v) == 1] + list(nbr)
        for s in starts:
            if s in seen:
                continue
            chain, prev, cur = [s], None, s
            seen.add(s)
            while True:
                nxt = [x for x in nbr[cur] if x != prev and x not in seen]
                if not nxt:
                    break
                prev, cur = cur, nxt[0]
                chain.append(cur)
                seen.add(cur)
            closed = len(chain) > 2 and chain[0] in nbr[chain[-1]]
            ids = np.array(chain)
            out.append((self.edges[ids], t[ids], closed))
        return out

    def points(self, edges, t):
        return (1 - t)[:, None] * self.v[edges[:, 0]] + t[:, None] * self.v[edges[:, 1]]


def loop_length(pts, closed=True):
    d = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
    return d + (np.linalg.norm(pts[0] - pts[-1]) if closed else 0.0)


def loop_near(surface, point, normal, target):
    """The closed section loop of plane (point, normal) nearest to target."""
    best = None
    for edges, t, closed in surface.section(point, normal):
        if not closed:
            continue
        pts = surface.points(edges, t)
        dist = _dist_to_loop(pts, target, normal)
        if best is None or dist < best[0]:
            best = (dist, edges, t)
    if best is None:
        raise RuntimeError(f"no closed section near {target}")
    return best[1], best[2]


def _dist_to_loop(pts, target, normal):
    """0 if target lies inside the loop (projected on its plane), else distance to it."""
    n = normal / np.linalg.norm(normal)
    u = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    w = np.cross(n, u)
    p2 = np.stack([(pts - target) @ u, (pts - target) @ w], axis=1)
    # Winding number of the origin around the polygon.
    ang = np.arctan2(p2[:, 1], p2[:, 0])
    dang = np.diff(np.concatenate([ang, ang[:1]]))
    dang = (dang + np.pi) % (2 * np.pi) - np.pi
    if abs(dang.sum()) > np.pi:
        return 0.0
    return float(np.linalg.norm(p2, axis=1).min())


def torso_loop(surface, z, centre):
    return loop_near(surface, np.array([0, 0, z]), UP, centre)


def arc(surface, a, b, via, normal=None):
    """The section path from near a to near b, on the side passing nearest via.

    The cutting plane contains a and b, and via unless a normal is given.
    Returns (edges, t) ordered from a to b.
    """
    if normal is None:
        normal = np.cross(b - a, via - a)
    best = None
    for edges, t, closed in surface.section(a, normal):
        pts = surface.points(edges, t)
        ia = int(np.argmin(np.linalg.norm(pts - a, axis=1)))
        ib = int(np.argmin(np.linalg.norm(pts - b, axis=1)))
        gap = np.linalg.norm(pts[ia] - a) + np.linalg.norm(pts[ib] - b)
        if best is None or gap < best[0]:
            best = (gap, edges, t, closed, ia, ib, pts)
    _, edges, t, closed, ia, ib, pts = best
    n = len(pts)
    if ia <= ib:
        fwd = np.arange(ia, ib + 1)
        bwd = np.concatenate([np.arange(ia, -1, -1), np.arange(n - 1, ib - 1, -1)]) if closed else None
    else:
        fwd = np.concatenate([np.arange(ia, n), np.arange(0, ib + 1)]) if closed else None
        bwd = np.arange(ia, ib - 1, -1)
    cands = [c for c in (fwd, bwd) if c is not None]
    choice = min(cands, key=lambda c: np.linalg.norm(pts[c] - via, axis=1).min())
    return edges[choice], t[choice]


def derive(vertices, faces, bones, bone_labels, main_faces):
    """The Anny MeasurementDefinition from the mean body and its joints."""
    s = Surface(vertices, main_faces)
    v = s.v
    height = v[:, 2].max()
    joint = {name: bones[bone_labels.index(name)] for name in bone_labels}

    # Sagittal (x = 0) section: the body's outline seen from the side.
    mid_edges, mid_t = max(
        ((e, t) for e, t, c in s.section(np.zeros(3), LEFT) if c), key=lambda et: len(et[0])
    )
    mid = s.points(mid_edges, mid_t)
    crotch = mid[np.argmin(np.where(mid[:, 2] > 0.3 * height, mid[:, 2], np.inf))]
    spine_y = joint["spine03"][1]

    def midline(z, side):
        """Front (side=-1) or back (+1) midline surface point at height z."""
        near = mid[np.abs(mid[:, 2] - z) < 0.01]
        return near[np.argmax(side * near[:, 1])]

    def centre(z):
        return np.array([0.0, spine_y, z])

    def torso_perimeter(z):
        # Tape (convex-hull) girth: a section dipping into the gap between the
        # legs or under the breasts should not decide the level.
        e, t = torso_loop(s, z, centre(z))
        return _hull_perimeter(s.points(e, t)[:, :2])

    paths = {}
    # --- circumferences -----------------------------------------------------
    zs = np.linspace(0.55 * height, 0.70 * height, 31)
    z_waist = zs[np.argmin([torso_perimeter(z) for z in zs])]
    paths["natural_waist"] = ("closed", *torso_loop(s, z_waist, centre(z_waist)), UP)

    zs = np.linspace(crotch[2] + 0.03, z_waist, 31)
    z_hip = zs[np.argmax([torso_perimeter(z) for z in zs])]
    paths["maximum_hip"] = ("closed", *torso_loop(s, z_hip, centre(z_hip)), UP)

    back = mid[(mid[:, 2] > crotch[2]) & (mid[:, 2] < z_waist) & (mid[:, 1] > spine_y)]
    z_glute = back[np.argmax(back[:, 1]), 2]
    paths["gluteal_hip"] = ("closed", *torso_loop(s, z_glute, centre(z_glute)), UP)

    front = mid[(mid[:, 2] > z_glute) & (mid[:, 2] < z_waist) & (mid[:, 1] < spine_y)]
    # The navel is the deepest dent of the front midline between hips and waist.
    order = np.argsort(front[:, 2])
    fy = front[order, 1]
    smooth = np.convolve(fy, np.ones(3) / 3, mode="same")
    k = int(np.argmax(smooth[1:-1])) + 1
    z_navel = front[order][k, 2]
    paths["belly_button_waist"] = ("closed", *torso_loop(s, z_navel, centre(z_navel)), UP)

    chest_region = (v[:, 2] > z_waist + 0.05) & (v[:, 2] < joint["upperarm01.L"][2]) & (np.abs(v[:, 0]) < 0.15)
    z_bust = v[chest_region][np.argmin(v[chest_region][:, 1]), 2]
    paths["chest"] = ("closed", *torso_loop(s, z_bust, centre(z_bust)), UP)

    neck_axis = joint["head"] - joint["neck01"]
    paths["neck"] = ("closed", *loop_near(s, joint["neck02"], neck_axis, joint["neck02"]), neck_axis)

    sh, el, wr = joint["upperarm01.L"], joint["lowerarm01.L"], joint["wrist.L"]
    mid_arm = (sh + el) / 2
    paths["upper_arm"] = ("closed", *loop_near(s, mid_arm, el - sh, mid_arm), el - sh)
    paths["wrist"] = ("closed", *loop_near(s, wr, wr - el, wr), wr - el)

    knee = joint["lowerleg01.L"]
    paths["knee"] = ("closed", *loop_near(s, np.array([0, 0, knee[2]]), UP, knee), UP)

    hip_joint = joint["upperleg01.L"]

    def thigh_centre(z):
        f = (hip_joint[2] - z) / (hip_joint[2] - knee[2])
        return hip_joint + f * (knee - hip_joint)

    zs = np.linspace(crotch[2] - 0.12, crotch[2] - 0.01, 23)
    per = [loop_length(s.points(*loop_near(s, np.array([0, 0, z]), UP, thigh_centre(z)))) for z in zs]
    z_thigh = zs[int(np.argmax(per))]
    paths["maximum_thigh"] = ("closed", *loop_near(s, np.array([0, 0, z_thigh]), UP, thigh_centre(z_thigh)), UP)

    # --- lengths ------------------------------------------------------------
    cervicale = midline(joint["neck01"][2], +1)
    # Shoulder point: where the vertical through the shoulder joint leaves the top of the shoulder.
    near_sh = v[np.linalg.norm(v[:, :2] - sh[:2], axis=1) < 0.015]
    shoulder_l = near_sh[np.argmax(near_sh[:, 2])]
    sh_r = joint["upperarm01.R"]
    near_sr = v[np.linalg.norm(v[:, :2] - sh_r[:2], axis=1) < 0.015]
    shoulder_r = near_sr[np.argmax(near_sr[:, 2])]

    # Sleeve lengths run along the top (outside) of the A-posed arm.
    elbow_top = _top_point(s, el, el - sh)
    wrist_top = _top_point(s, wr, wr - el)
    upper = arc(s, shoulder_l, elbow_top, _top_point(s, (sh + el) / 2, el - sh),
                normal=np.cross(elbow_top - shoulder_l, el - shoulder_l))
    lower = arc(s, elbow_top, wrist_top, _top_point(s, (el + wr) / 2, wr - el),
                normal=np.cross(wrist_top - elbow_top, wr - elbow_top))
    e2, t2 = np.concatenate([upper[0], lower[0][1:]]), np.concatenate([upper[1], lower[1][1:]])
    e1, t1 = arc(s, cervicale, shoulder_l, cervicale + 0.2 * UP, normal=np.cross(shoulder_l - cervicale, UP))
    paths["shoulder_to_midhand"] = ("open", e2, t2, None)
    paths["neck_shoulder_elbow_wrist"] = ("open", np.concatenate([e1, e2[1:]]), np.concatenate([t1, t2[1:]]), None)

    paths["across_back_shoulder_neck"] = ("open", *arc(s, shoulder_l, shoulder_r, cervicale), None)

    z_fold = crotch[2] + 0.02 * height
    paths["neck_to_gluteal_hip"] = (
        "open", *arc(s, cervicale, midline(z_fold, +1), midline(z_glute, +1), normal=LEFT), None)

    waist_front, waist_back = midline(z_waist, -1), midline(z_waist, +1)
    paths["natural_waist_rise"] = ("open", *arc(s, waist_front, waist_back, crotch, normal=LEFT), None)

    wl = s.points(paths["natural_waist"][1], paths["natural_waist"][2])
    waist_side = wl[np.argmax(wl[:, 0])]
    kl = s.points(paths["knee"][1], paths["knee"][2])
    knee_out, knee_in = kl[np.argmax(kl[:, 0])], kl[np.argmin(kl[:, 0])]
    # The inseam starts on the inner thigh just below the crotch: a plane through
    # the crotch point itself only grazes the surface there.
    tl = s.points(*loop_near(s, crotch - 0.01 * UP, UP, thigh_centre(crotch[2] - 0.01)))
    inner_thigh = tl[np.argmin(tl[:, 0])]
    ankle = joint["foot.L"]
    al = s.points(*loop_near(s, np.array([0, 0, ankle[2]]), UP, ankle))
    ankle_out, ankle_in = al[np.argmax(al[:, 0])], al[np.argmin(al[:, 0])]
    # Both leg lengths are chains of plane arcs: to the knee, to the ankle, then
    # down the foot to the floor, each arc on the inner (or outer) side.
    for name, top, knee_pt, ankle_pt, side in (
        ("outer_natural_waist_to_floor", waist_side, knee_out, ankle_out, LEFT),
        ("crotch_knee_floor", inner_thigh, knee_in, ankle_in, -LEFT),
    ):
        floor = _lowest_in_plane(s, ankle_pt, FRONT, x_min=0.02, near_x=ankle_pt[0])
        pieces = [
            arc(s, p, q, (p + q) / 2 + 0.03 * side, normal=np.cross(q - p, side))
            for p, q in ((top, knee_pt), (knee_pt, ankle_pt), (ankle_pt, floor))
        ]
        edges = np.concatenate([pieces[0][0]] + [e[1:] for e, _ in pieces[1:]])
        ts = np.concatenate([pieces[0][1]] + [t[1:] for _, t in pieces[1:]])
        paths[name] = ("open", edges, ts, None)

    return _assemble(s, paths, len(vertices), faces, main_faces)


def _hull_perimeter(points2d):
    from scipy.spatial import ConvexHull

    return ConvexHull(points2d).area  # in 2-D, "area" is the perimeter


def _top_point(s, joint, limb):
    """The surface vertex straight 'up' from a limb joint, perpendicular to the limb."""
    d = limb / np.linalg.norm(limb)
    o = UP - (UP @ d) * d
    o /= np.linalg.norm(o)
    rel = s.v - joint
    along = rel @ o
    off = np.linalg.norm(rel - along[:, None] * o, axis=1)
    off = np.where((along > 0) & (along < 0.12), off, np.inf)
    cand = np.argsort(off)[:4]  # the vertices nearest the ray
    return s.v[cand[np.argmax(along[cand])]]


def _lowest_in_plane(s, point, normal, x_min, near_x):
    """The lowest section point of plane (point, normal) on the left foot, near x = near_x."""
    pts = np.concatenate([s.points(e, t) for e, t, _ in s.section(point, normal)])
    pts = pts[(pts[:, 0] > x_min) & (np.abs(pts[:, 0] - near_x) < 0.02)]
    return pts[np.argmin(pts[:, 2])]


def _assemble(s, paths, n_vertices, faces, main_faces):
    pv, pw, nxt, pm = [], [], [], []
    kinds = []
    basis = np.zeros((19, 2, 3))
    for m, name in enumerate(MEASUREMENT_NAMES):
        if name == "height":
            kinds.append("vertical_extent")
            continue
        if name == "weight":
            kinds.append("volume")
            continue
        kind, edges, t, normal = paths[name]
        kinds.append(kind)
        start = len(pv)
        for (a, b), tt in zip(edges, t):
            pv.append([a, b, a])
            pw.append([1 - tt, tt, 0.0])
            pm.append(m)
        end = len(pv)
        nxt += list(range(start + 1, end)) + [start if kind == "closed" else end - 1]
        if kind == "closed":
            n = normal / np.linalg.norm(normal)
            u = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
            u /= np.linalg.norm(u)
            basis[m] = [u, np.cross(n, u)]
    return MeasurementDefinition(
        point_vertices=np.asarray(pv, np.int32),
        point_weights=np.asarray(pw, np.float32),
        point_next=np.asarray(nxt, np.int32),
        point_measurement=np.asarray(pm, np.int32),
        plane_basis=basis.astype(np.float32),
        volume_faces=closed_surface(main_faces, n_vertices),
        n_vertices=n_vertices,
        kinds=tuple(kinds),
        density=1026.0,
        topology="anny",
    )


def anny_reference(sex: str = "female"):
    """The mean adult Anny body of that sex, its joints, faces and main-component faces."""
    import torch
    import trimesh

    from jaxbody.data import synth

    model = synth.anny_model()
    age = float(synth.age_slider(40.0))
    with torch.no_grad():
        out = model(phenotype_kwargs={"gender": torch.tensor([synth.FEMALE if sex == "female" else synth.MALE],
                                                                   dtype=model.dtype),
                                      "age": torch.tensor([age], dtype=model.dtype)})
    v = out["rest_vertices"][0].numpy()
    bones = out["rest_bone_heads"][0].numpy()
    shift = np.array([(v[:, 0].min() + v[:, 0].max()) / 2, (v[:, 1].min() + v[:, 1].max()) / 2, v[:, 2].min()])
    faces = synth.anny_faces()
    labels = trimesh.graph.connected_component_labels(trimesh.Trimesh(v, faces, process=False).face_adjacency,
                                                      node_count=len(faces))
    main = faces[labels == np.bincount(labels).argmax()]
    return v - shift, bones - shift, list(model.bone_labels), faces, main
