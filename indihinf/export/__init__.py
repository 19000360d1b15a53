"""Controllers out to the autopilot: Paparazzi airframe fragments, C99 headers and JSON (docs/export.md)."""

from indihinf.export.export import TARGETS, ExportCheck, ExportResult, export_controller, write_export

__all__ = ["TARGETS", "ExportCheck", "ExportResult", "export_controller", "write_export"]
