"""Imports every command module so that its commands attach to :data:`pipeline.cli.app`.

One name per command module, sorted. Each module imports heavy libraries inside its
commands only.
"""

from pipeline.cli import (
    demo,  # noqa: F401
    evaluate,  # noqa: F401
    export,  # noqa: F401
    extract,  # noqa: F401
    fit,  # noqa: F401
    gap,  # noqa: F401
    import_csv,  # noqa: F401
    info,  # noqa: F401
    record,  # noqa: F401
    rig,  # noqa: F401
    rig_shape,  # noqa: F401
    rig_snapshot,  # noqa: F401
    solve,  # noqa: F401
    validate,  # noqa: F401
)
