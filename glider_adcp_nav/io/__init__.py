"""Readers and writers of files (netCDF, bags): the I/O layer above the core."""
