"""``aicbba experiment``: the selector's figures and tables (learned.py), Table II (daemon.py) and
the fault campaign (faults.py) in one group. Imported by the root group when ``experiment`` runs."""

from __future__ import annotations

from .daemon import table2_command
from .faults import faults_command
from .learned import experiment_app

experiment_app.command("table2")(table2_command)
experiment_app.command("faults")(faults_command)

__all__ = ["experiment_app"]
