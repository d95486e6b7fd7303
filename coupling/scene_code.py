"""Code a scene can make rockfall run, and the consent it needs (docs/security.md).

Three scene keys name files that are executed, not read as data:
- `[[membrane]] law_file`: a Python file, executed to register user material laws;
- `[extensions] files`: Python files, executed (coupling.extensions) to register contact laws,
  component kinds and observers the scene names;
- `[mesh] file` when it is a gmsh script (anything that is not a .msh mesh, whatever its
  name): gmsh executes it, and a script can run shell commands (`SystemCall`).

They run only with consent: `rockfall run/sweep/convergence --allow-code`, or
`Simulation(..., allow_code=True)` in Python. Without it the scene is refused with one line
naming the file and key; `rockfall check` never runs them (it lists them instead).
"""
import os

from .scene import SceneError, resolve_path

HINT = "pass --allow-code to allow it (allow_code=True in Python)"


def code_in_scene(scene):
    """[(key, resolved path, what it is)] of the files this scene would execute."""
    from meshes.gmsh_io import is_gmsh_script
    found = []
    m = scene.get("mesh")
    if m is not None and m.get("generator") not in ("rectangle", "barrier") and m.get("file"):
        path = resolve_path(scene, m["file"], "[mesh].file")
        try:
            script = is_gmsh_script(path)
        except OSError as e:
            raise SceneError(f"{scene['_file']}: [mesh].file: cannot read {path} ({e.strerror})") from None
        if script:
            found.append(("[mesh].file", path, "a gmsh script (not a .msh mesh): gmsh executes it"))
    for i, mem in enumerate(scene.get("membrane") or ()):
        if mem.get("law_file"):
            path = os.path.realpath(resolve_path(scene, mem["law_file"], f"[[membrane]] {i}.law_file"))
            found.append((f"[[membrane]] {i}.law_file", path, "a Python file: executed to register material laws"))
    from .extensions import KEY, files
    for _, path in files(scene):
        found.append((KEY, path, "a Python file: executed to register extensions (contact laws, component kinds, "
                                  "observers)"))
    return found


def require_consent(scene, key, path, allow_code):
    """SceneError unless the scene may run its code (allow_code True)."""
    if allow_code is not True:
        raise SceneError(f"{scene['_file']}: {key}: {os.path.basename(path)} runs code; {HINT}")


def stood_in(scene):
    """Laws of law_file membranes that are not registered (rockfall check stands in for them)."""
    with_file = [m for m in scene.get("membrane") or () if m.get("law_file")]
    if not with_file:
        return []
    from structure_fenicsx import material_laws
    return [m["law"] for m in with_file if m["law"] not in material_laws.names("membrane")]
