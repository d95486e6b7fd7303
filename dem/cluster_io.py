"""Sphere-cluster file format (CSV) used in meshes/clusters/.

Format (UTF-8 text):
  - lines starting with '#' are comments; a comment of the form '# key = value' with key
    ``mass_kg`` or ``density_kg_m3`` gives the rock's nominal mass (kg) or density (kg/m^3);
    other '# key = value' comments are kept as metadata strings;
  - one header line ``x,y,z,radius``;
  - one line per sphere: centre x, y, z (m, cluster frame) and radius (m), comma separated.
"""
import math

import numpy as np

HEADER = "x,y,z,radius"
_NUMERIC_KEYS = ("mass_kg", "density_kg_m3")


def read_cluster_file(path):
    """Read a cluster file; returns (centres (n,3), radii (n,), metadata dict).
    Raises ValueError naming the file and line on any parse or value error."""
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.read().splitlines()
    except OSError as exc:
        raise ValueError(f"cluster file {path}: cannot be read ({exc.strerror})") from None
    meta = {}
    rows = []
    header_seen = False
    for ln, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            body = line[1:].strip()
            if "=" in body:
                key, _, val = body.partition("=")
                key = key.strip()
                val = val.strip()
                if key in _NUMERIC_KEYS:
                    try:
                        v = float(val)
                    except ValueError:
                        raise ValueError(f"cluster file {path} line {ln}: {key} '{val}' is not "
                                         "a number") from None
                    if not (v > 0 and math.isfinite(v)):
                        raise ValueError(f"cluster file {path} line {ln}: {key} {v} must be > 0")
                    meta[key] = v
                else:
                    meta[key] = val
            continue
        if not header_seen:
            if line.replace(" ", "").lower() != HEADER:
                raise ValueError(f"cluster file {path} line {ln}: expected header '{HEADER}', "
                                 f"got '{line}'")
            header_seen = True
            continue
        parts = [p.strip() for p in line.split(",")]
        if len(parts) != 4:
            raise ValueError(f"cluster file {path} line {ln}: expected 4 values x,y,z,radius, "
                             f"got {len(parts)}")
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            raise ValueError(f"cluster file {path} line {ln}: '{line}' is not four numbers") \
                from None
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"cluster file {path} line {ln}: values must be finite")
        if not vals[3] > 0:
            raise ValueError(f"cluster file {path} line {ln}: radius {vals[3]:g} must be > 0")
        rows.append(vals)
    if not header_seen:
        raise ValueError(f"cluster file {path}: no header line '{HEADER}'")
    if not rows:
        raise ValueError(f"cluster file {path}: no spheres")
    a = np.array(rows)
    return a[:, :3].copy(), a[:, 3].copy(), meta


def write_cluster_file(path, centres, radii, *, mass=None, density=None, comment=None):
    """Write a cluster file (format in this module's docstring); mass in kg, density kg/m^3."""
    centres = np.asarray(centres, dtype=float).reshape(-1, 3)
    radii = np.asarray(radii, dtype=float).reshape(-1)
    with open(path, "w", encoding="utf-8") as f:
        f.write("# rockfall-barrier sphere cluster: columns x,y,z = sphere centre (m, cluster "
                "frame), radius (m); '#' lines are comments; '# mass_kg = M' or "
                "'# density_kg_m3 = RHO' sets the mass\n")
        if comment:
            for line in str(comment).splitlines():
                f.write(f"# {line}\n")
        if mass is not None:
            f.write(f"# mass_kg = {float(mass):.6g}\n")
        if density is not None:
            f.write(f"# density_kg_m3 = {float(density):.6g}\n")
        f.write(HEADER + "\n")
        for c, r in zip(centres, radii):
            f.write(f"{c[0]:.6f},{c[1]:.6f},{c[2]:.6f},{r:.6f}\n")
