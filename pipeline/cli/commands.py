"""Imports every command module so that its commands attach to :data:`pipeline.cli.app`.

One line per module; keep them sorted. Each module imports heavy libraries inside its
commands only.
"""

from pipeline.cli import demo  # noqa: F401
from pipeline.cli import evaluate  # noqa: F401
from pipeline.cli import export  # noqa: F401
from pipeline.cli import extract  # noqa: F401
from pipeline.cli import fit  # noqa: F401
from pipeline.cli import import_csv  # noqa: F401
from pipeline.cli import info  # noqa: F401
from pipeline.cli import record  # noqa: F401
from pipeline.cli import rig  # noqa: F401
from pipeline.cli import rig_shape  # noqa: F401
from pipeline.cli import rig_snapshot  # noqa: F401
from pipeline.cli import solve  # noqa: F401
from pipeline.cli import validate  # noqa: F401
