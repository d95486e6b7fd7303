"""What a scene builds: the mesh, the structure's components, the rocks and walls (the DEM),
and the DEM-FEM interface with the nets' triangle set in the DEM.

Only the parts a scene declares are built: `dem` is imported only with rocks, dolfinx only
with structural components. Building checks the input (the components' finalize, the initial
state, the rocks' initial overlaps) and raises SceneError with one line naming the key.
"""
import numpy as np

from .scene import SceneError


class Model:
    """X (n, 3) node coordinates [m] or None, groups, structure (or None), dem (or None),
    interface (a NetInterface, or None without rocks and a membrane) and net_set (the net's
    triangle-set index in the DEM, or None)."""

    def __init__(self, scene, comm, allow_code=False):
        from .build_structure import load_mesh
        from .extensions import load_extensions
        self.scene = scene
        load_extensions(scene, allow_code)          # what they register, the scene may name
        self.X, self.groups = load_mesh(scene, allow_code)
        self.structure = None
        self.dem = None
        self.interface = None
        self.net_set = None
        if scene["membrane"] or scene["truss"] or scene["sliding_cable"] or scene["component"]:
            self._build_structure(comm, allow_code)
        if scene["rock"] or scene["wall"]:
            if not scene["rock"]:
                raise SceneError(f"{scene['_file']}: [[wall]]: walls without rocks do nothing")
            from .build_dem import build_dem
            self.dem = build_dem(scene, self.X, self.groups)
        if self.dem is not None and self.structure is not None and scene["membrane"]:
            self._add_net_to_dem()
        if self.dem is not None:
            from .build_dem import check_initial_overlaps
            check_initial_overlaps(scene, self.dem)

    def _build_structure(self, comm, allow_code):
        from .build_structure import build_structure, check_initial_state, finalize_error
        scene = self.scene
        self.structure, _ = build_structure(scene, self.X, self.groups, comm, allow_code)
        try:
            self.structure.finalize()
        except SceneError:
            raise
        except ValueError as e:
            raise SceneError(f"{scene['_file']}: {finalize_error(scene, str(e))}") from None
        check_initial_state(scene, self.structure)

    def _add_net_to_dem(self):
        """The membranes' triangles as one moving triangle set of the DEM, tied to the
        structure's nodes by a NetInterface."""
        from dem.hertz_mindlin import ContactMaterial
        from .interface import NetInterface
        from .build_structure import group_cells
        cells = np.vstack([group_cells(self.scene, self.groups, m["group"], "triangle", "[[membrane]]")
                           for m in self.scene["membrane"]])
        self.interface = NetInterface(self.structure, cells)
        st = self.scene["structure"]
        mat = ContactMaterial(young=st["contact_young"], poisson=st["contact_poisson"], name="net")
        x, v = self.interface.pull()
        self.net_set = self.dem.add_triangle_set(x.copy(), self.interface.triangles, mat, velocities=v.copy(),
                                                 moving=True, name="net")
        # after each step gather only the interface nodes near the rocks (identical results)
        self.interface.track(self.dem)

    def sync_net(self):
        """Give the DEM the interface nodes' current positions and velocities (after the
        structure's state was set: a dead load, a restored checkpoint)."""
        if self.interface is not None:
            x, v = self.interface.pull()
            self.dem.set_triangle_nodes(x, v, self.net_set)

    def destroy(self):
        if self.interface is not None:
            self.interface.destroy()
        if self.structure is not None:
            self.structure.destroy()
