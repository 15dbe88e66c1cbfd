"""Names of the coupling schemes that the linear stability analysis (:mod:`sasa.stability`) models.

Kept apart from the analysis so that the command line can list them without loading numpy.
"""
from __future__ import annotations

__all__ = ["SAMPLED_DATA_SCHEMES", "SCHEMES"]

SAMPLED_DATA_SCHEMES = ("sampled-data", "sampled-data-jacobi", "sampled-data-jacobi-compensated")
"""The sampled-data realisation (:mod:`sasa.sampled`) in the orderings a host offers (see
:func:`sasa.stability.sampled_data_matrix`)."""
SCHEMES = ("sampled", "gauss-seidel", "gauss-seidel-controller-first", "jacobi", "implicit",
           "implicit-hold") + SAMPLED_DATA_SCHEMES
"""Every scheme :meth:`sasa.stability.SasaStability.spectral_radius` accepts."""
