"""pdr-batch: a batch pipeline for inertial (IMU) recordings.

Implements the methods of Collin, Davidson, Kirkko-Jaakkola and Leppäkoski,
"Inertial Sensors and Their Applications". Equation numbers in docstrings are the chapter's.
"""

__version__ = "0.1.0"
