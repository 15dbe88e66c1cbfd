"""FMU layer: interface descriptions, FMI 2.0 shells (pythonfmu) and the build.

* :mod:`sasa.fmi.interface` -- one variable list per component (names, units, ranges)
* :mod:`sasa.fmi.shells` -- the shell logic and the pythonfmu ``Fmi2Slave`` shells over the
  physics objects; :mod:`sasa.fmi.shells3` -- the same logic on pythonfmu3's ``Fmi3Slave``
* :mod:`sasa.fmi.build` -- :func:`~sasa.fmi.build.build_fmus` writes SasaPlant.fmu,
  SasaController.fmu, SasaReference.fmu, SasaMarkers.fmu and SasaVoltage.fmu (units and
  ModelStructure post-processed); :mod:`sasa.fmi.cbuild` the native (C) FMUs

Importing this package imports neither pythonfmu nor the builder.
"""
