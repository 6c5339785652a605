"""Calibrating a fleet: many cameras in one run, on this machine or a Dask cluster.

``calibrate_fleet(jobs, client=None, out=DIR)`` runs one task per camera on
``dask.distributed`` (a ``LocalCluster`` by default; the ``fleet`` extra), writes each
camera's folder atomically and one row per camera in ``DIR/fleet.csv``, and on a re-run reuses
every complete folder. See docs/fleet.md and the ``raycam calibrate-fleet`` command.
"""

from __future__ import annotations

from .jobs import SIMULATED_MODELS, FleetJob, as_jobs, load_manifest
from .report import format_summary, records_of
from .runner import FLEET_CSV, FLEET_FIGURE, calibrate_fleet
from .store import read_fleet_csv
from .worker import RECORD_FIELDS, run_job

__all__ = ["FleetJob", "load_manifest", "as_jobs", "calibrate_fleet", "run_job", "read_fleet_csv", "format_summary",
           "records_of", "RECORD_FIELDS", "SIMULATED_MODELS", "FLEET_CSV", "FLEET_FIGURE"]
