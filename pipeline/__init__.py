"""softik: data-driven inverse kinematics for soft robots.

The package is a pipeline of stages (record, extract, fit, validate, export) over a learning
cube, real or virtual. Importing ``pipeline`` loads nothing heavy, so that
``pipeline.runtime`` stays numpy-only. Where things live:

- ``config/``: ``params.toml``, loaded once by the CLI and checked against the one declaration
  of every key (``config/keys.py``: type, range, unit, default);
- ``recording/``: the MCAP recording format (topics, schemas, messages, metadata, writer and
  reader), shared by ``record`` and ``extract``;
- ``rig/``: the learning cube, virtual or real (finger, cameras, motor board);
- the stages: ``record/``, ``extract/`` (and ``import_csv.py``), ``models/`` (fit),
  ``validate/``, ``export.py``, ``evaluate/``, with ``runtime/`` the IK runtime a controller
  loads and ``cli/`` the thin command line over them.
"""

from pipeline.errors import SoftIKError

__all__ = ["SoftIKError", "__version__"]

__version__ = "0.1.0"
