"""DEM of rigid rocks: sphere clusters, contact laws (Hertz-Mindlin by default), triangle-set walls
(the net).

Pure NumPy + Numba (never dolfinx / structure_fenicsx / coupling).  SI units throughout.

Modules (one concept each):
  cluster          sphere clusters, mass properties over the union of spheres, principal frame
  cluster_io       the cluster CSV format of meshes/clusters/
  generators       fill a box / ellipsoid with N spheres; the paper's T092 / T089 blocks
  contact_material ContactMaterial and the pair properties E*, G*, mu, e
  contact_laws     the contact-law interface and registry; hertz_mindlin (the default HM+D
                   law, restitution -> damping map, Hertz formulas), linear_spring_dashpot,
                   coulomb_spring (the shared tangential spring), kernels (a law's kernels)
  hertz_mindlin    the old import path of the Hertz-Mindlin names and ContactMaterial
  compat           the Numba version-specific calls (a dispatcher's compiled entry)
  quaternion       quaternions and the free-rotor splitting (NO_SQUISH family)
  rigid_body       velocity-Verlet kick/drift of all rocks
  triangle_geometry closest point on a triangle with its (canonical) feature
  contact_search   grids and Verlet pair lists (sphere-triangle), cell list (sphere-sphere)
  triangle_contact sphere-triangle narrow phase, each contact once, forces to the nodes
  triangle_set     TriangleSet: nodes, velocities, connectivity, material, contact state
  walls            infinite planes; rigid triangle walls are static TriangleSets
  sphere_contact   sphere-sphere contacts between different rocks
  time_step        recommended dt (Hertz contact duration, Rayleigh) and its reasons
  system_step      the whole DEM step (kicks, drift, planes, every triangle set) in one
                   compiled call; the rock-state block layout
  system           DemSystem: the state and step(dt); the API the coupling calls

Typical use (coupling)::

    from dem import Cluster, ContactMaterial, DemSystem
    rock = Cluster.from_file("meshes/clusters/t092.csv")            # mass from the file
    s = DemSystem(gravity=(0, -9.81, 0))
    s.add_rock(rock, ContactMaterial(2e6, 0.25, friction=0.4, restitution=0.6),
               position=(0, 12, -3), velocity=(0, -12.08, 10.01), angular_velocity=(22, 0, 0))
    net = s.add_triangle_set(x0, triangles, ContactMaterial(2e6, 0.25))
    for n in range(steps):
        s.set_triangle_nodes(x, v, net)      # (n_nodes, 3) positions / velocities at t_{n+1}
        s.step(dt)
        f = s.triangle_node_forces(net)      # (n_nodes, 3) N on the nodes at t_{n+1}
"""
from .cluster import Cluster
from .contact_material import ContactMaterial
from .system import DemSystem
from .triangle_set import TriangleSet

__all__ = ["Cluster", "ContactMaterial", "DemSystem", "TriangleSet"]
