"""A scene's extensions: `[extensions] files`, Python files that register what the scene names.

An extension is one file plus one registration (docs/extending.md): the file calls
`dem.contact_laws.register`, `structure_fenicsx.component.register_kind` or
`coupling.output_observer.register`, and the scene selects the name (`[dem] law`,
`[[component]] kind`, `[output] observers`). Each file is executed once, in the order given,
before the model is built, as a module of its own (a unique name in sys.modules, so its
classes, dataclasses and Numba functions behave as in any imported module); it imports what it
needs itself. A file with the same contents is executed once per process: a second Simulation
of the scene (a sweep's, a convergence ladder's) neither re-registers nor recompiles.

The files are code: they run only with consent (coupling.scene_code: `--allow-code`,
`allow_code=True`), and `rockfall check` never runs them; there, the names only they would
register cannot be checked (`unregistered`).
"""
import hashlib
import os
import sys

from .scene import SceneError, resolve_path

KEY = "[extensions].files"
_LOADED = {}            # (real path, SHA-256 of the contents) -> the module they made


def files(scene):
    """[(the path as written, its resolved real path)] of the scene's extension files."""
    return [(rel, os.path.realpath(resolve_path(scene, rel, KEY)))
            for rel in (scene.get("extensions") or {}).get("files") or ()]


def load_extensions(scene, allow_code=False):
    """Execute the scene's extension files in order (each once per process). allow_code: True
    runs them; False refuses the scene (SceneError naming the first file); "skip" runs
    nothing (`rockfall check`). A file that raises: one SceneError line naming it."""
    if allow_code == "skip":
        return
    from .scene_code import require_consent
    found = files(scene)
    for _, path in found:                   # consent for all before any runs
        require_consent(scene, KEY, path, allow_code)
    for rel, path in found:
        _load(scene, rel, path)


def _load(scene, rel, path):
    try:
        with open(path, "rb") as f:
            source = f.read()
    except OSError as e:
        raise SceneError(f"{scene['_file']}: {KEY}: cannot read {rel} ({e.strerror})") from None
    digest = hashlib.sha256(source).hexdigest()
    if (path, digest) in _LOADED:
        return _LOADED[path, digest]
    import importlib.util
    name = "rockfall_extension_" + hashlib.sha256(f"{path}\0{digest}".encode()).hexdigest()[:16]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module              # dataclasses, pickling and Numba look modules up here
    try:
        exec(compile(source, path, "exec"), module.__dict__)
    except (Exception, SystemExit) as e:     # a user's file: any error is one line naming it
        del sys.modules[name]
        text = str(e).strip().splitlines()
        what = f"{type(e).__name__}: {text[0]}" if text else type(e).__name__
        raise SceneError(f"{scene['_file']}: {KEY}: {rel}: {what}") from None
    _LOADED[path, digest] = module
    return module


def unregistered(scene):
    """[(key, name)] of the names the scene selects that are not registered now, when it has
    extension files (one of them would register them; `rockfall check` does not run them):
    [dem].law, [[component]] i.kind, [output].observers. [] without extension files (an
    unknown name is then an error)."""
    if not (scene.get("extensions") or {}).get("files"):
        return []
    missing = []
    if scene.get("rock"):
        from dem import contact_laws
        if scene["dem"]["law"] not in contact_laws.names():
            missing.append(("[dem].law", scene["dem"]["law"]))
    if scene.get("component"):
        from structure_fenicsx import component
        for i, c in enumerate(scene["component"]):
            try:
                component.kind(c["kind"])
            except ValueError:
                missing.append((f"[[component]] {i}.kind", c["kind"]))
    from .output_observer import OBSERVERS
    missing += [("[output].observers", n) for n in scene["output"]["observers"] if n not in OBSERVERS]
    return missing
