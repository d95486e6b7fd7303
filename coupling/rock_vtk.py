"""rocks.pvd + rocks/rocks_<k>.vtu: the spheres of every rock as a ParaView time series, one
frame at each time structure.xdmf gets one (output rows that are multiples of xdmf_interval).

Each frame is a VTK XML UnstructuredGrid (ASCII) with one point and one VTK_VERTEX cell per
sphere; point data: `radius` [m], `rock` (the rock's index in the scene), `velocity` and
`angular_velocity` (the rock's centre-of-mass velocity [m/s] and world angular velocity
[rad/s]) and `sphere_velocity` (v + w x (c - x_cm) at the sphere centre c [m/s]). The .pvd
index lists the frames with their times [s]: open rocks.pvd beside structure.xdmf, and
render the points as spheres (Point Gaussian representation, Gaussian radius = `radius`, or
a Glyph filter of type Sphere scaled by `radius` with scale factor 2).

Why VTK XML + .pvd and not XDMF + HDF5: it needs no library (h5py is not a dependency), it
is plain text a test can parse with the standard library, and a frame is a file of its own,
so a restart appends frames without rewriting earlier data.
"""
import os

import numpy as np

from .atomic_files import write_text
from .output_observer import OutputObserver

FOLDER = "rocks"
INDEX = "rocks.pvd"


def _array(name, values, kind="Float64", ncomp=1):
    flat = " ".join(f"{v:.10g}" if kind == "Float64" else str(int(v)) for v in np.ravel(values))
    return (f'<DataArray type="{kind}" Name="{name}" NumberOfComponents="{ncomp}" format="ascii">'
            f"{flat}</DataArray>")


def frame_xml(centres, radii, rock, vel, omega, sph_vel):
    """The .vtu text of one frame (n spheres)."""
    n = len(radii)
    pd = "".join([_array("radius", radii), _array("rock", rock, "Int64"),
                  _array("velocity", vel, ncomp=3), _array("angular_velocity", omega, ncomp=3),
                  _array("sphere_velocity", sph_vel, ncomp=3)])
    cells = (_array("connectivity", np.arange(n), "Int64") + _array("offsets", np.arange(1, n + 1), "Int64")
             + '<DataArray type="UInt8" Name="types" format="ascii">' + " ".join(["1"] * n) + "</DataArray>")
    return ('<?xml version="1.0"?>\n<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian">\n'
            f'<UnstructuredGrid><Piece NumberOfPoints="{n}" NumberOfCells="{n}">\n'
            f'<PointData Scalars="radius">{pd}</PointData>\n'
            f'<Points>{_array("Points", centres, ncomp=3)}</Points>\n'
            f"<Cells>{cells}</Cells>\n</Piece></UnstructuredGrid>\n</VTKFile>\n")


def index_xml(frames):
    rows = "".join(f'<DataSet timestep="{t:.10g}" part="0" file="{f}"/>\n' for t, f in frames)
    return ('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n<Collection>\n'
            f"{rows}</Collection>\n</VTKFile>\n")


class RockFrames(OutputObserver):
    name = "rock_frames"

    @staticmethod
    def enabled(sim):
        return sim.dem is not None and sim.scene["output"]["rock_frames"]

    def open(self, out, sim, saved=None):
        super().open(out, sim, saved)
        self.frames = [tuple(f) for f in (saved or {}).get("frames", [])]
        self.on = sim.rank == 0
        if self.on:
            os.makedirs(os.path.join(out, FOLDER), exist_ok=True)

    def at_output(self, t, step):
        if step % self.sim._xdmf_every or not self.on:
            return
        dem = self.sim.dem
        x, r = dem.sphere_positions()
        rock = dem.sph_rock
        vel, omega = dem.velocities, dem.angular_velocities
        arm = x - dem.pos[rock]
        sph_vel = vel[rock] + np.cross(omega[rock], arm)
        name = f"{FOLDER}/rocks_{len(self.frames):06d}.vtu"
        write_text(os.path.join(self.out, name), frame_xml(x, r, rock, vel[rock], omega[rock], sph_vel))
        self.frames.append((float(t), name))
        write_text(os.path.join(self.out, INDEX), index_xml(self.frames))

    def state_dict(self):
        return {"frames": list(self.frames)}
