"""The model parameters of the kinematics and dynamics nodes."""

from __future__ import annotations

from typing import TYPE_CHECKING

from kinestream.core.errors import KinestreamError
from kinestream.core.model.loading import ModelSettings, load_model

if TYPE_CHECKING:
    from rclpy.node import Node

    from kinestream.core.model.osim import OsimModel


def declare_model(node: Node) -> OsimModel:
    """Declare the model parameters (:func:`model_settings`) and load the model they name.

    Raises:
        KinestreamError: no model given, or the model cannot be loaded.

    """
    return load_model(model_settings(node))


def model_settings(node: Node) -> ModelSettings:
    """Declare the model parameters and return their values.

    ``model`` (.osim, a CusToM BiomechanicalModel.mat, or ``custom``), ``custom_tables``,
    ``height`` (m), ``mass`` (kg), ``calibration`` (a calibration file, for ``custom``).

    Raises:
        KinestreamError: no model given.

    """
    model = str(node.declare_parameter('model', '').value)
    if not model:
        msg = 'parameter model: give the .osim model, a CusToM BiomechanicalModel.mat, or custom'
        raise KinestreamError(msg)
    return ModelSettings(
        model=model,
        tables=str(node.declare_parameter('custom_tables', '').value) or None,
        height=float(node.declare_parameter('height', 0.0).value),
        mass=float(node.declare_parameter('mass', 0.0).value),
        calibration=str(node.declare_parameter('calibration', '').value) or None,
    )
