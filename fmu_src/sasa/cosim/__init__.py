"""The co-simulation engine: scenario files, fixed-step and implicit masters over FMPy, results,
metrics, plots.

It knows FMUs only through FMI (FMPy) and modelDescription.xml: any FMI 2.0 or 3.0
co-simulation FMU can take a component's place, and nothing here names a sasa component. The
callers (:mod:`sasa.cli`, :mod:`sasa.study`, :mod:`sasa.interop`, :mod:`sasa.campaign`) pass in
what is specific to them, such as the hook that builds missing FMUs.
"""
