"""pug: an implementation of the PUG/L cognitive architecture.

The package is a cascade, each layer importing only those below it:

    errors            positions and the one user-error type
    syntax/           reading .pug text: reader -> builder -> AST; printer; loader
    memory            the long-term memories (knowledge base) built from the AST
    check             validation of a knowledge base (pug check)
    expr              expressions compiled once into Python closures
    beliefs           pattern matching and belief inference (veracities)
    state             intentions, control values and process predictions
    worlds/           environments behind one interface (rover2d, process)
    simulate          mental simulation and motive utilities
    learn             analytical acquisition of skills and affordance concepts
    motion, task      motion planning and task planning
    agent             the decision cycle
    cli               the `pug` command
    api, gym          the public Python API and the Gymnasium bridges (docs/api.md)

The public surface (docs/api.md): `pug.load`, `pug.Agent`, `pug.World`, `pug.PugError`,
`pug.CycleRecord`, `pug.RunResult`, `pug.bundled` and `pug.gym` (extra `pug[gym]`). They
are imported on first use, so `import pug` (and the `pug` command) stays light.
"""

__version__ = "0.1.0"

_PUBLIC = {
    "load": "pug.api",
    "Agent": "pug.api",
    "CycleRecord": "pug.agent",
    "RunResult": "pug.agent",
    "World": "pug.worlds.base",
    "WorldEvent": "pug.worlds.base",
    "PugError": "pug.errors",
    "PugErrors": "pug.errors",
    "bundled": "pug.resources",
}

__all__ = [*_PUBLIC, "gym"]


def __getattr__(name: str):
    import importlib

    if name == "gym":
        return importlib.import_module("pug.gym")
    if name in _PUBLIC:
        value = getattr(importlib.import_module(_PUBLIC[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'pug' has no attribute {name!r}")
