"""Named exceptions of the perception package (tests assert their messages)."""
from __future__ import annotations


class PerceptionError(Exception):
    """Base class of every perception error."""


class ObservationError(PerceptionError, ValueError):
    """An image, depth map, intrinsics or pose has the wrong shape, dtype or values."""


class DepthUnitError(ObservationError):
    """A depth map is in the wrong unit (e.g. millimetres passed where metres are expected)."""


class CameraFileError(ObservationError):
    """A camera file (intrinsics and ``camera_pose``) is unreadable, or a key is missing or bad.

    The message is ``<path>: <what is wrong with key>; allowed: <what key may be>``.

    Attributes:
        path: the camera file.
        key: the missing or bad key, or None when the file as a whole is wrong.
        allowed: what the key (or the file) may be.
    """

    def __init__(self, path: object, key: str | None, problem: str, allowed: str) -> None:
        self.path, self.key, self.allowed = str(path), key, allowed
        super().__init__(f"{path}: {problem}; allowed: {allowed}")


class InstanceError(PerceptionError, ValueError):
    """A segmentation instance has a bad mask or confidence."""


class PlateNotFoundError(PerceptionError):
    """No plate plane could be found in the depth image."""


class Real2SimError(PerceptionError, ValueError):
    """An instance cannot be reconstructed (empty mask, no valid depth, unknown food)."""


class AdapterError(PerceptionError):
    """An optional model adapter (Grounded-SAM, DepthAnything, ControlNet) failed."""


class AdapterUnavailableError(AdapterError):
    """The adapter's model files or Python packages are not present locally (nothing is downloaded)."""


class SyntheticPlateError(PerceptionError, ValueError):
    """A synthetic plate was asked for with an unknown level or name."""
