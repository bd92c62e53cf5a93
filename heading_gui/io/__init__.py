"""Readers (delimited text, Excel, NMEA 0183), alignment and the trial project file. No Qt here."""
