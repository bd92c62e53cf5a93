"""The test protocol (PDF and paper): see :mod:`heading_gui.report.protocol` for the API.

Importing this package does not import Qt; the protocol module imports it when it renders.
"""
