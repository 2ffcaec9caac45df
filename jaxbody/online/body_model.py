"""The trained model for one sex: :class:`BodyModel`, everything the online stage needs.

A BodyModel holds the template and faces, the measurement definition, the
feature statistics, the training measurements (its Imputer learned from
them), the held-out split, and per method the affine maps and collapsed
vertex basis (:class:`~jaxbody.online.maps.MethodMaps`). It also holds the
population's residual shape modes (:mod:`jaxbody.training.residual`, the
inverse fit's shape space) and the arms' vertex shares and shoulder rings
(:mod:`jaxbody.deformation.articulation`). It is a PyTree (jit/vmap-able);
:mod:`jaxbody.model` stores it in one checksummed file, and
:mod:`jaxbody.training.pipeline` makes it.
"""

from __future__ import annotations

import json

import equinox as eqx
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from jaxbody.measurements.definition import MeasurementDefinition
from jaxbody.measurements.real_people import MARGIN_STD, real_statistics
from jaxbody.online.imputer import Imputer
from jaxbody.online.maps import DEFAULT_METHOD
from jaxbody.online.reshape import Body, reshape

__all__ = ["BodyModel"]


PLAUSIBLE_STD = 5.0  # a synthetic population's plausible range: its mean +- this many std


class BodyModel(eqx.Module):
    """A trained reshaping model for one sex (a PyTree: jit/vmap-friendly).

    Shapes: V vertices, F faces, N_train / N_test bodies, K residual modes.
    Lengths in metres inside meshes; measurements in mm and kg.
    """

    template: Float[Array, "V 3"]
    faces: Int[Array, "F 3"]
    masks: Bool[Array, "F 19"]  # RFE relevance masks
    spring_masks: Bool[Array, "F 19"]  # SPRING part bindings
    methods: dict  # name -> MethodMaps
    feature_mean: Float[Array, "19"]  # of the raw features (jaxbody.measurements.features)
    feature_std: Float[Array, "19"]
    train_measurements: Float[Array, "N_train 19"]
    test_measurements: Float[Array, "N_test 19"]
    residual_modes: Float[Array, "K V 3"]  # one population std each, metres
    arm_shares: Float[Array, "2 V"]  # each vertex's share of the left and right arm
    shoulder_rings: Float[Array, "2 V"]  # weights whose product with the vertices is each shoulder's centre
    imputer: Imputer  # from real people (config imputer = "real") or fitted on train_measurements; not stored
    test_ids: tuple = eqx.field(static=True)
    definition: MeasurementDefinition
    sex: str = eqx.field(static=True)
    config_json: str = eqx.field(static=True)  # the training config, as JSON (hashable)
    dataset_hash: str = eqx.field(static=True)

    @property
    def n_vertices(self) -> int:
        return self.template.shape[0]

    @property
    def config(self) -> dict:
        return json.loads(self.config_json)

    @property
    def plausible_range(self) -> tuple[np.ndarray, np.ndarray, str]:
        """(low (19,), high (19,), what they are): the measurements (mm, kg) the model accepts.

        A model whose Imputer comes from real people (config ``imputer = "real"``)
        accepts what real people measure (:mod:`jaxbody.measurements.real_people`);
        others their training population's mean +- PLAUSIBLE_STD std.
        """
        if self.config.get("imputer") == "real":
            st = real_statistics(self.sex)
            return st.low, st.high, f"real people's extremes +- {MARGIN_STD:g} std"
        mean, std = np.asarray(self.imputer.mean, np.float64), np.asarray(self.imputer.std, np.float64)
        return mean - PLAUSIBLE_STD * std, mean + PLAUSIBLE_STD * std, f"training mean +- {PLAUSIBLE_STD:g} std"

    def reshape(self, measurements: dict, method: str = DEFAULT_METHOD, *, impute: bool = True,
                solver: str = "collapsed", exact: bool = False) -> Body:
        """A body from measurements (mm, kg); see :func:`jaxbody.online.reshape.reshape`."""
        return reshape(self, measurements, method, impute=impute, solver=solver, exact=exact)
