"""Physical constants shared by every module (defined once here)."""
from __future__ import annotations

G0 = 9.80665  # m/s², standard gravity (CGPM 1901): unit conversions g → m/s² and the nominal static norm
