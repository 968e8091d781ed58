"""Export of the WBC: its deploy step as a `runtime` artifact (`export_wbc`), and the recorded
sim steps that check an artifact against the in-process policy (`record`, `max_errors`)."""

from wbc.export.artifact import ExportConfig, export_wbc
from wbc.export.recording import Recording, max_errors, mismatches, record

__all__ = ["ExportConfig", "Recording", "export_wbc", "max_errors", "mismatches", "record"]
