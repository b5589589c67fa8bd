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
"""

__version__ = "0.1.0"
