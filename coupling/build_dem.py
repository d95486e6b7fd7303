"""Builds the DEM part a scene declares: rocks, planes, rigid triangle walls.

Imports only `dem` (never dolfinx), so a DEM-only scene runs without the structure.
"""
import math

import numpy as np

from .scene import SceneError, resolve_path


def contact_material(scene, entry, name):
    from dem.contact_material import ContactMaterial
    d = scene["dem"]
    pick = {k: (entry.get(k) if entry.get(k) is not None else d[k]) for k in ("young", "poisson", "friction", "restitution")}
    return ContactMaterial(young=pick["young"], poisson=pick["poisson"], friction=pick["friction"],
                           restitution=pick["restitution"], name=name)


def rigid_material(scene, entry, name):
    """Walls are rigid for the contact law (E = inf); friction/restitution: the wall's, if given."""
    from dem.contact_material import ContactMaterial
    return ContactMaterial(young=math.inf, poisson=entry.get("poisson") or scene["dem"]["poisson"],
                           friction=entry.get("friction"), restitution=entry.get("restitution"), name=name)


def contact_law(scene):
    """The ContactLaw of [dem] law with [dem] law_params (a SceneError naming the key: an
    unknown law lists the registered ones)."""
    from dem import contact_laws
    d, fname = scene["dem"], scene["_file"]
    name = d.get("law", contact_laws.DEFAULT)
    if name not in contact_laws.names():
        raise SceneError(f"{fname}: [dem].law: unknown contact law {name!r} "
                         f"(known: {', '.join(contact_laws.names())})")
    try:
        return contact_laws.create(name, d.get("law_params"))
    except ValueError as e:
        raise SceneError(f"{fname}: [dem].law_params: {str(e).splitlines()[0]}") from None


def quaternion_axis_angle(axis, angle_deg):
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    h = 0.5 * math.radians(angle_deg)
    return np.concatenate([[math.cos(h)], math.sin(h) * a])


def _cluster(scene, r, where):
    """The rock's Cluster; the file's spheres held to the ranges of [[rock]] radius and
    position (a SceneError naming `where`.cluster otherwise)."""
    from dem.cluster import Cluster
    from dem.cluster_io import read_cluster_file
    from .scene import COORD, LENGTH
    fname = scene["_file"]
    path = resolve_path(scene, r["cluster"], where + ".cluster")
    try:
        centres, radii, _ = read_cluster_file(path)
    except (ValueError, OSError) as e:
        raise SceneError(f"{fname}: {where}.cluster: {str(e).splitlines()[0]}") from None
    bad = (radii < LENGTH[0]) | (radii > LENGTH[1])
    if bad.any():
        raise SceneError(f"{fname}: {where}.cluster: sphere {int(np.argmax(bad))} has radius "
                         f"{float(radii[bad][0]):g} m, outside [{LENGTH[0]:g}, {LENGTH[1]:g}] m")
    if np.abs(centres).max() > COORD:
        raise SceneError(f"{fname}: {where}.cluster: sphere centres beyond {COORD:g} m")
    try:
        return Cluster.from_file(path, density=r["density"], mass=r["mass"])
    except (ValueError, OSError) as e:
        raise SceneError(f"{fname}: {where}.cluster: {str(e).splitlines()[0]}") from None


def _check_rock_mass(scene, cl, where):
    """The mass a density gives must lie in the accepted mass range (inertia and the contact
    step are built from it)."""
    from .scene import MASS_MAX
    if not (1e-6 <= cl.mass <= MASS_MAX) or not np.all(np.isfinite(cl.inertia)) or not np.all(cl.inertia > 0):
        raise SceneError(f"{scene['_file']}: {where}.density: gives a rock of {cl.mass:.3g} kg, outside "
                         f"[1e-06, {MASS_MAX:g}] kg")


def build_dem(scene, X, groups):
    """DemSystem with the scene's rocks and walls (the net is added by the coupling)."""
    from dem.cluster import Cluster
    from dem.system import DemSystem
    fname = scene["_file"]
    system = DemSystem(gravity=scene["gravity"]["vector"], law=contact_law(scene))
    where = "[[rock]]"
    try:
        for i, r in enumerate(scene["rock"]):
            where = f"[[rock]] {i}"
            if r["cluster"] is not None:
                cl = _cluster(scene, r, where)
            else:
                cl = Cluster.sphere(r["radius"], density=r["density"], mass=r["mass"], name=r["name"])
            _check_rock_mass(scene, cl, where)
            # orientation: the file's geometry rotated about its centre of mass
            q = quaternion_axis_angle(r["rotation_axis"], r["rotation_angle"])
            system.add_rock(cl, contact_material(scene, r, r["name"]), position=r["position"],
                            velocity=r["velocity"], angular_velocity=r["angular_velocity"],
                            orientation=q, name=r["name"])
        for i, w in enumerate(scene["wall"]):
            where = f"[[wall]] {i}"
            mat = rigid_material(scene, w, w["name"])
            if w["type"] == "plane":
                system.add_plane(w["point"], w["normal"], mat, name=w["name"])
            else:
                from .build_structure import group_cells
                if X is None:
                    raise SceneError(f"{fname}: [[wall]] {i}.group: a triangle wall needs a [mesh]")
                tri = group_cells(scene, groups, w["group"], "triangle", f"[[wall]] {i}.group")
                nodes, local = np.unique(tri, return_inverse=True)
                system.add_triangle_wall(X[nodes], local.reshape(tri.shape), mat, name=w["name"])
    except SceneError:
        raise
    except ValueError as e:
        raise SceneError(f"{fname}: {where}: {str(e).splitlines()[0]}") from None
    return system


def _triangle_overlaps(p, r, x, tri, lo, hi):
    """Largest overlap r - distance [m] of a sphere (centre p, radius r) with triangles
    tri of nodes x (lo, hi: their bounding boxes), or -inf if none is within r."""
    from dem.triangle_geometry import point_triangle_distance2
    near = np.nonzero(((lo - r <= p) & (p <= hi + r)).all(axis=1))[0]
    if not len(near):
        return -math.inf
    d2 = min(point_triangle_distance2(p[0], p[1], p[2], x, *(int(n) for n in tri[j])) for j in near)
    return r - math.sqrt(d2)


def initial_overlaps(dem):
    """Every initial overlap of a rock's sphere: a list of (overlap / radius, overlap [m],
    radius [m], rock index, what it overlaps).  Planes: radius minus the signed distance of
    the centre (a centre behind the plane counts more than a radius); triangle sets (rigid
    walls, the net): radius minus the distance to the nearest triangle; rocks: the sum of the
    radii minus the centre distance, relative to the smaller sphere."""
    sx, sr = dem.sphere_positions()
    rock_of = dem.sph_rock
    names = [name for _, _, name in dem.rocks]
    found = []
    for p in dem.planes:
        d = (sx - p.point[None, :]) @ p.normal
        for k in np.nonzero(sr - d > 0)[0]:
            found.append(((sr[k] - d[k]) / sr[k], sr[k] - d[k], sr[k], int(rock_of[k]), f"{p.name!r} (plane)"))
    for ts in dem.triangle_sets:
        x = np.ascontiguousarray(ts.x)
        tri = ts.triangles
        lo, hi = x[tri].min(axis=1), x[tri].max(axis=1)
        kind = "the net" if ts.moving else "triangle wall"
        for k in range(len(sr)):
            ov = _triangle_overlaps(sx[k], float(sr[k]), x, tri, lo, hi)
            if ov > 0:
                found.append((ov / sr[k], ov, float(sr[k]), int(rock_of[k]), f"{ts.name!r} ({kind})"))
    for a in range(len(dem.rocks)):
        for b in range(a + 1, len(dem.rocks)):
            ia, ib = np.nonzero(rock_of == a)[0], np.nonzero(rock_of == b)[0]
            d = np.linalg.norm(sx[ia][:, None, :] - sx[ib][None, :, :], axis=2)
            ov = sr[ia][:, None] + sr[ib][None, :] - d
            rmin = np.minimum(sr[ia][:, None], sr[ib][None, :])
            k = np.unravel_index(np.argmax(ov / rmin), ov.shape)
            if ov[k] > 0:
                found.append((ov[k] / rmin[k], ov[k], rmin[k], a, f"rock {names[b]!r}"))
    return found


def check_initial_overlaps(scene, dem):
    """SceneError naming [[rock]] i.position when a sphere starts deeper than
    checks.max_initial_overlap x its radius inside a plane, a triangle set or another rock."""
    limit = scene["checks"]["max_initial_overlap"]
    worst = {}
    for frac, ov, r, i, what in initial_overlaps(dem):
        if frac > limit and (i not in worst or frac > worst[i][0]):
            worst[i] = (frac, ov, r, what)
    if worst:
        i = min(worst)
        frac, ov, r, what = worst[i]
        raise SceneError(f"{scene['_file']}: [[rock]] {i}.position: the rock starts {ov:.3g} m inside {what}, "
                         f"{frac:.2f} of its sphere radius {r:.3g} m (more than checks.max_initial_overlap = "
                         f"{limit:g}); move it out")
