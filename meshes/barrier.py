"""Parametric attenuator barrier (paper sections 3-4, Fig. 7) as one gmsh model.

Axes as in the paper: y vertical (up), z horizontal, normal to the net and pointing away from
the slope (the rock's travel direction), x along the barrier. The slope toe is at y = 0,
z = 0; the near-vertical face recedes with height: z_face(y) = -y / tan(slope_angle).

Parts (physical groups; nodes are shared where parts meet):
- "posts": n posts (`post_elements` truss elements each, default one: the interior nodes
  of a chain of pinned truss elements have no bending stiffness, so a post of several
  elements is a mechanism for loads across it and buckles in compression; more elements
  spread its mass along it and resolve its axial waves, for studies that hold the posts
  across; scenes cannot ask for it), feet on the face at height `post_foot_height`, leaning out of the face by
  `post_inclination_deg` from vertical; "post_feet", "post_heads" are point groups.
- "net": the membrane, a vertical rectangle hung from the post heads, spanning from the first to
  the last post, `net_hanging_length` down; one structured panel per post bay, so the post
  heads are nodes of its top edge. "net_top", "net_bottom" are its edges (lines).
- "top_rope": the sliding cable's path: anchor -> deflection roller -> first post head -> the
  net's top edge -> last post head -> anchor. Its interior nodes are the net's top-edge nodes.
- "retention_ropes": two per post head, up the slope to anchors on the face (2 n ropes; the
  paper has six for three posts); "lateral_ropes": from the outer post heads sideways to
  anchors on the face (two). `rope_elements` elements each (no-compression trusses: a
  rope of several elements sags under its weight between its ends).
- "anchors": all fixed points (rope anchors and the roller).
- "slope": the face as a coarse rigid triangle wall for the DEM.

What the paper leaves open (anchor positions, inclinations, hanging length, the roller) is
chosen plausibly here; every value is a parameter and is written into the scene file.
"""
import math
import os
from dataclasses import dataclass, asdict, fields

import numpy as np


@dataclass
class BarrierGeometry:
    n_posts: int = 3                    # [-]
    post_spacing: float = 9.0           # [m] (paper: 9 m)
    post_height: float = 8.0            # [m] (paper: 8 m)
    post_inclination_deg: float = 30.0  # [deg] from vertical, leaning out of the face
    post_foot_height: float = 15.0      # [m] above the slope toe
    slope_angle_deg: float = 80.0       # [deg] face angle from horizontal ("near-vertical")
    slope_height: float = 35.0          # [m] modelled face height
    net_hanging_length: float = 12.0    # [m] from the top rope down
    mesh_size: float = 0.5              # [m] net element size
    retention_rise: float = 4.0         # [m] retention anchors above the post heads
    retention_spread: float = 3.0       # [m] retention anchors' offset along x from each post
    lateral_offset: float = 6.0         # [m] lateral anchors beyond the outer posts (x)
    top_anchor_offset: float = 4.0      # [m] top-rope roller/anchors beyond the outer posts (x)
    roller: bool = True                 # deflection roller on the first side (paper Fig. 3A)
    slope_mesh_size: float = 3.0        # [m] triangle size of the rigid slope wall
    rope_elements: int = 1              # [-] truss elements per retention and lateral rope
    post_elements: int = 1              # [-] truss elements per post (a mechanism if > 1, see above)

    def check(self):
        """ValueError naming the parameter for geometry that cannot make a barrier."""
        def need(cond, msg):
            if not cond:
                raise ValueError(f"barrier geometry: {msg}")
        need(isinstance(self.n_posts, int) and self.n_posts >= 2, f"n_posts = {self.n_posts} must be an integer >= 2")
        for k in ("rope_elements", "post_elements"):
            need(isinstance(getattr(self, k), int) and getattr(self, k) >= 1,
                 f"{k} = {getattr(self, k)} must be an integer >= 1")
        for k in ("post_spacing", "post_height", "post_foot_height", "slope_height", "mesh_size",
                  "retention_spread", "lateral_offset", "top_anchor_offset", "slope_mesh_size"):
            need(getattr(self, k) > 0, f"{k} = {getattr(self, k)} must be > 0")
        need(self.net_hanging_length > 0, f"net_hanging_length = {self.net_hanging_length} must be > 0 (a net shorter than zero)")
        need(0 < self.slope_angle_deg <= 90, f"slope_angle_deg = {self.slope_angle_deg} must be in (0, 90]")
        need(0 <= self.post_inclination_deg < 80, f"post_inclination_deg = {self.post_inclination_deg} must be in [0, 80)")
        need(self.retention_rise >= 0, f"retention_rise = {self.retention_rise} must be >= 0")
        need(self.mesh_size <= self.post_spacing,
             f"mesh_size = {self.mesh_size} m is larger than the post spacing {self.post_spacing} m")
        need(self.mesh_size <= self.net_hanging_length,
             f"mesh_size = {self.mesh_size} m is larger than the net's hanging length {self.net_hanging_length} m")
        top = self.head_height() + self.retention_rise
        need(top < self.slope_height,
             f"posts too tall for the slope: post heads + retention anchors reach {top:.2f} m, "
             f"the slope is {self.slope_height} m high")
        need(self.head_height() - self.net_hanging_length > 0,
             f"the net ({self.net_hanging_length} m) hangs below the slope toe (post heads at {self.head_height():.2f} m)")
        zh = self.head_z()
        need(zh > self.face_z(self.head_height() - self.net_hanging_length) + 0.5,
             "the net would cut into the slope: increase post_inclination_deg or shorten the net")

    # geometry helpers [m]
    def face_z(self, y):
        return -y / math.tan(math.radians(self.slope_angle_deg)) if self.slope_angle_deg < 90 else 0.0

    def head_height(self):
        return self.post_foot_height + self.post_height * math.cos(math.radians(self.post_inclination_deg))

    def head_z(self):
        return self.face_z(self.post_foot_height) + self.post_height * math.sin(math.radians(self.post_inclination_deg))

    def post_x(self):
        return np.arange(self.n_posts) * self.post_spacing

    def impact_height(self):
        return self.head_height() - 0.5 * self.net_hanging_length

    @classmethod
    def from_dict(cls, d):
        names = {f.name for f in fields(cls)}
        for k in d:
            if k not in names:
                raise ValueError(f"barrier geometry: unknown parameter {k!r}")
        return cls(**d)

    def to_dict(self):
        d = asdict(self)
        for k in ("rope_elements", "post_elements"):
            if d[k] == 1:
                del d[k]                     # the default: the mesh cache keys stay as they were
        return d


def build_barrier(geom, path):
    """Mesh the barrier with gmsh and write it to `path` (.msh, format 4.1). Returns path."""
    geom.check()
    from .gmsh_io import gmsh_session
    with gmsh_session() as gmsh:
        gmsh.model.add("attenuator")
        occ = gmsh.model.geo
        h = geom.mesh_size
        yh, zh = geom.head_height(), geom.head_z()
        yb = yh - geom.net_hanging_length
        xs = geom.post_x()

        def pt(x, y, z, size=h):
            return occ.addPoint(float(x), float(y), float(z), size)

        heads = [pt(x, yh, zh) for x in xs]
        feet = [pt(x, geom.post_foot_height, geom.face_z(geom.post_foot_height)) for x in xs]
        bottoms = [pt(x, yb, zh) for x in xs]
        nx = max(1, int(math.ceil(geom.post_spacing / h)))
        ny = max(1, int(math.ceil(geom.net_hanging_length / h)))
        top_lines, bottom_lines, side_lines, panels = [], [], [], []
        for i in range(geom.n_posts):
            side_lines.append(occ.addLine(heads[i], bottoms[i]))
        for i in range(geom.n_posts - 1):
            top_lines.append(occ.addLine(heads[i], heads[i + 1]))
            bottom_lines.append(occ.addLine(bottoms[i], bottoms[i + 1]))
            loop = occ.addCurveLoop([top_lines[i], side_lines[i + 1], -bottom_lines[i], -side_lines[i]])
            panels.append(occ.addPlaneSurface([loop]))
        posts = [occ.addLine(feet[i], heads[i]) for i in range(geom.n_posts)]
        anchors, retention, lateral = [], [], []
        ya = yh + geom.retention_rise
        for i, x in enumerate(xs):
            for dx in (-geom.retention_spread, geom.retention_spread):
                a = pt(x + dx, ya, geom.face_z(ya))
                anchors.append(a)
                retention.append(occ.addLine(heads[i], a))
        for i, dx in ((0, -geom.lateral_offset), (geom.n_posts - 1, geom.lateral_offset)):
            a = pt(xs[i] + dx, yh, geom.face_z(yh))
            anchors.append(a)
            lateral.append(occ.addLine(heads[i], a))
        # top rope: [anchor -> roller ->] first head ... last head -> anchor
        rope = []
        xl, xr = xs[0] - geom.top_anchor_offset, xs[-1] + geom.top_anchor_offset
        if geom.roller:
            roller = pt(xl, yh + 0.5, geom.face_z(yh + 0.5))
            anchor_l = pt(xl, yh - 4.0, geom.face_z(yh - 4.0))
            anchors += [roller, anchor_l]
            rope += [occ.addLine(anchor_l, roller), occ.addLine(roller, heads[0])]
        else:
            anchor_l = pt(xl, yh, geom.face_z(yh))
            anchors.append(anchor_l)
            rope.append(occ.addLine(anchor_l, heads[0]))
        rope += top_lines
        anchor_r = pt(xr, yh, geom.face_z(yh))
        anchors.append(anchor_r)
        rope.append(occ.addLine(heads[-1], anchor_r))
        # the slope face as a rigid wall, wider than the barrier
        x0, x1 = xs[0] - 15.0, xs[-1] + 15.0
        sp = geom.slope_mesh_size
        s_pts = [pt(x0, 0.0, 0.0, sp), pt(x1, 0.0, 0.0, sp),
                 pt(x1, geom.slope_height, geom.face_z(geom.slope_height), sp),
                 pt(x0, geom.slope_height, geom.face_z(geom.slope_height), sp)]
        s_lines = [occ.addLine(s_pts[k], s_pts[(k + 1) % 4]) for k in range(4)]
        slope = occ.addPlaneSurface([occ.addCurveLoop(s_lines)])
        occ.synchronize()
        mesh = gmsh.model.mesh
        for l in top_lines + bottom_lines:
            mesh.setTransfiniteCurve(l, nx + 1)
        for l in side_lines:
            mesh.setTransfiniteCurve(l, ny + 1)
        for s in panels:
            mesh.setTransfiniteSurface(s, "Alternate")
        for l in posts:
            mesh.setTransfiniteCurve(l, geom.post_elements + 1)
        for l in retention + lateral:
            mesh.setTransfiniteCurve(l, geom.rope_elements + 1)
        for l in [r for r in rope if r not in top_lines]:
            mesh.setTransfiniteCurve(l, 2)          # one element per top-rope piece off the net
        add = gmsh.model.addPhysicalGroup
        name = gmsh.model.setPhysicalName
        for dim, tags, label in ((2, panels, "net"), (1, top_lines, "net_top"), (1, bottom_lines, "net_bottom"),
                                 (1, posts, "posts"), (1, retention, "retention_ropes"), (1, lateral, "lateral_ropes"),
                                 (1, rope, "top_rope"), (0, feet, "post_feet"), (0, heads, "post_heads"),
                                 (0, anchors, "anchors"), (2, [slope], "slope")):
            name(dim, add(dim, tags), label)
        mesh.generate(2)
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        gmsh.write(str(path))
        gmsh.model.remove()
    return path


if __name__ == "__main__":
    import argparse
    p = argparse.ArgumentParser(description="write the attenuator barrier mesh")
    p.add_argument("out", nargs="?", default="meshes/barrier.msh")
    for f in fields(BarrierGeometry):
        p.add_argument("--" + f.name.replace("_", "-"), type=type(f.default) if f.type is not bool else int, default=None)
    a = vars(p.parse_args())
    out = a.pop("out")
    g = BarrierGeometry(**{k: (bool(v) if isinstance(BarrierGeometry.__dataclass_fields__[k].default, bool) else v)
                           for k, v in a.items() if v is not None})
    print(build_barrier(g, out))
