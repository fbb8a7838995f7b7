"""Errors raised by kinestream.core: each names the file, field or topic at fault."""


class KinestreamError(Exception):
    """Base class of every error raised by kinestream.core."""


class CaptureError(KinestreamError):
    """A motion-capture file cannot be read or is inconsistent."""


class BagError(KinestreamError):
    """A recording cannot be written, read or recovered."""


class ModelError(KinestreamError):
    """A model file or table is malformed or uses what kinestream does not support."""


class RideError(KinestreamError):
    """A ride's parameters, profile or trajectory are invalid, or reach a singular configuration."""
