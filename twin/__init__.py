"""twin: digital twin of a PMSM-driven single-joint flexible manipulator.

Implements the anti-disturbance tracking controller of Zhou, Lin and Yi, "Anti-Disturbance
Tracking Control for a Class of PMSM Driven-Based Flexible Manipulator Systems With Input
Saturation and Angular Velocity Constraint", IEEE Access; misprints are read as documented in
docs/errata.md (cited as "errata E<n>"). Importing ``twin`` loads only numpy and scipy.
"""

__version__ = "0.1.0"
