"""Builds the DEM part a scene declares: rocks, planes, rigid triangle walls.

Imports only `dem` (never dolfinx), so a DEM-only scene runs without the structure.
"""
import math

import numpy as np

from .scene import SceneError, resolve_path


def contact_material(scene, entry, name):
    from dem.hertz_mindlin import ContactMaterial
    d = scene["dem"]
    pick = {k: (entry.get(k) if entry.get(k) is not None else d[k]) for k in ("young", "poisson", "friction", "restitution")}
    return ContactMaterial(young=pick["young"], poisson=pick["poisson"], friction=pick["friction"],
                           restitution=pick["restitution"], name=name)


def rigid_material(scene, entry, name):
    """Walls are rigid for the contact law (E = inf); friction/restitution: the wall's, if given."""
    from dem.hertz_mindlin import ContactMaterial
    return ContactMaterial(young=math.inf, poisson=entry.get("poisson") or scene["dem"]["poisson"],
                           friction=entry.get("friction"), restitution=entry.get("restitution"), name=name)


def quaternion_axis_angle(axis, angle_deg):
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    h = 0.5 * math.radians(angle_deg)
    return np.concatenate([[math.cos(h)], math.sin(h) * a])


def build_dem(scene, X, groups):
    """DemSystem with the scene's rocks and walls (the net is added by the coupling)."""
    from dem.cluster import Cluster
    from dem.system import DemSystem
    fname = scene["_file"]
    system = DemSystem(gravity=scene["gravity"]["vector"])
    try:
        for i, r in enumerate(scene["rock"]):
            where = f"[[rock]] {i}"
            if r["cluster"] is not None:
                path = resolve_path(scene, r["cluster"], where + ".cluster")
                cl = Cluster.from_file(path, density=r["density"], mass=r["mass"])
            else:
                cl = Cluster.sphere(r["radius"], density=r["density"], mass=r["mass"], name=r["name"])
            # orientation: the file's geometry rotated about its centre of mass
            q = quaternion_axis_angle(r["rotation_axis"], r["rotation_angle"])
            system.add_rock(cl, contact_material(scene, r, r["name"]), position=r["position"],
                            velocity=r["velocity"], angular_velocity=r["angular_velocity"],
                            orientation=q, name=r["name"])
        for i, w in enumerate(scene["wall"]):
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
        raise SceneError(f"{fname}: {e}") from None
    return system
