"""FMU layer: interface descriptions, FMI 2.0 shells (pythonfmu) and the build.

* :mod:`sasa.fmi.interface` -- one variable list per component (names, units, ranges)
* :mod:`sasa.fmi.reader` -- the one reader from variable values (interface defaults plus
  overrides) to physics objects
* :mod:`sasa.fmi.shell_logic` and ``sasa.fmi.<component>_shell`` -- the backend-free shell logic
  over the physics objects; :mod:`sasa.fmi.shells` puts it on pythonfmu's ``Fmi2Slave``,
  :mod:`sasa.fmi.shells3` on pythonfmu3's ``Fmi3Slave``
* :mod:`sasa.fmi.build` -- :func:`~sasa.fmi.build.build_fmus` writes SasaPlant.fmu,
  SasaController.fmu, SasaReference.fmu, SasaMarkers.fmu and SasaVoltage.fmu (units and
  ModelStructure post-processed); :mod:`sasa.fmi.cbuild` the native (C) FMUs

Importing this package imports neither pythonfmu nor the builder.
"""
