"""Plant models: the paper's symmetric cylinder (``symmetric``), their equations and the design model (5).

A plant model is one unit (:class:`~ehservo.plant.base.PlantModel`); see
``docs/architecture.md`` ("add a plant model").
"""

from ehservo.plant.base import PLANTS, ParameterSet, PlantModel, plant_model
from ehservo.plant.design import DesignModel

__all__ = ["PLANTS", "DesignModel", "ParameterSet", "PlantModel", "plant_model"]
