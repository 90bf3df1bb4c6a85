"""Automatic quality checks of a dataset: ``audit_dataset(path) -> AuditReport``; ``audit(...)`` also writes it.

The report goes to ``--out``, or inside a workspace to ``audits/<dataset>.json`` (where ``demokit card``
finds it for the card's audit summary).
"""

from demokit.audit.checks import CHECKS, AuditConfig
from demokit.audit.findings import Finding
from demokit.audit.report import AuditReport, audit_dataset
from demokit.audit.report_file import dataset_name, read_report, report_path_in, write_report

__all__ = [
    "CHECKS",
    "AuditConfig",
    "AuditReport",
    "Finding",
    "audit_dataset",
    "dataset_name",
    "read_report",
    "report_path_in",
    "write_report",
]
