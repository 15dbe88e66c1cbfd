"""Adapters for hosts other than sasa's own master: SSP packages (export and import), FMUs with
integer codes for importers that skip Enumerations, libcosim, Ecos, the C host, and the
cross-check that runs one scenario in several of them."""
