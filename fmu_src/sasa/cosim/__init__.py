"""Co-simulation layer: scenario files, fixed-step masters over FMPy, results, metrics, plots, reports.

This layer knows FMUs only through FMI (FMPy): any FMI 2.0 co-simulation FMU can take a
component's place. The one sasa-specific import is ``sasa.fmi.build.build_fmus``, made lazily to
build missing standard FMUs.
"""
