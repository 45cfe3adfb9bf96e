"""Writing results: atomic files, tables, NetCDF histories, figures. Imports nothing else of the package."""
