"""The trained model for one sex: :class:`BodyModel`, the artifact every stage after training reads.

A BodyModel holds what it answers with, and nothing outside it is read to
answer: the template and faces, the measurement definition, the feature
statistics, the training measurements and the held-out split, per method the
affine maps and collapsed vertex basis (:class:`~jaxbody.model.maps.MethodMaps`)
and its measure basis (:mod:`jaxbody.model.measure_basis`), the Imputer
(:class:`~jaxbody.model.imputer.Imputer`: the statistics it was built from)
and the plausible range of each measurement, the population's residual shape
modes (:mod:`jaxbody.training.residual`), the mesh's smooth modes (refinement), each
measurement's local field (:mod:`jaxbody.training.local_fields`)
and the limbs' vertex shares and joint rings (arms at the shoulders, legs at the hips)
(:mod:`jaxbody.deformation.articulation`). What is derived from those
(each method's exact-mode space) is built once, by :func:`assemble`, when a
model is trained or loaded. It is a PyTree (jit/vmap-able);
:mod:`jaxbody.model.file` stores it in one checksummed file and
:mod:`jaxbody.training.pipeline` makes it.
"""

from __future__ import annotations

import json

import equinox as eqx
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from jaxbody.measurements.definition import MeasurementDefinition
from jaxbody.model.exact_space import ExactSpace, build_exact_space, incident_corners
from jaxbody.model.imputer import Imputer
from jaxbody.model.maps import DEFAULT_METHOD, MethodMaps
from jaxbody.model.measure_basis import MeasureBasis
from jaxbody.precision import device_array

__all__ = ["BodyModel", "assemble", "PLAUSIBLE_STD"]


PLAUSIBLE_STD = 5.0  # a synthetic population's plausible range: its mean +- this many std


class BodyModel(eqx.Module):
    """A trained reshaping model for one sex (a PyTree: jit/vmap-friendly). Make one with :func:`assemble`.

    Shapes: V vertices, F faces, N_train / N_test bodies, K residual modes, S smooth modes.
    Lengths in metres inside meshes; measurements in mm and kg.
    """

    template: Float[Array, "V 3"]
    faces: Int[Array, "F 3"]
    masks: Bool[Array, "F 19"]  # RFE relevance masks
    spring_masks: Bool[Array, "F 19"]  # SPRING part bindings
    methods: dict[str, MethodMaps]
    measure_bases: dict[str, MeasureBasis]  # per method: its 19 measurements as functions of its features
    exact_spaces: dict[str, ExactSpace]  # per method, derived (assemble): what exact mode moves in
    feature_mean: Float[Array, "19"]  # of the raw features (jaxbody.measurements.features)
    feature_std: Float[Array, "19"]
    train_measurements: Float[Array, "N_train 19"]
    test_measurements: Float[Array, "N_test 19"]
    residual_modes: Float[Array, "K V 3"]  # one population std each, metres
    smooth_modes: Float[Array, "V S"]  # the mesh graph Laplacian's lowest eigenvectors (refinement's residual)
    local_fields: Float[Array, "19 V 3"]  # each measurement's local field (exact mode's last resort), metres
    arm_shares: Float[Array, "2 V"]  # each vertex's share of the left and right arm
    shoulder_rings: Float[Array, "2 V"]  # weights whose product with the vertices is each shoulder's centre
    leg_shares: Float[Array, "2 V"]  # each vertex's share of the left and right leg
    hip_rings: Float[Array, "2 V"]  # weights whose product with the vertices is each hip's centre
    imputer: Imputer  # from real people (config imputer = "real") or fitted on train_measurements
    plausible_low: Float[np.ndarray, "19"]  # mm, kg: what the model accepts
    plausible_high: Float[np.ndarray, "19"]
    plausible_source: str = eqx.field(static=True)  # what the range is, in words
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
        accepts what real people measure (their extremes widened, as
        :mod:`jaxbody.measurements.real_people` ships them when it is trained);
        others their training population's mean +- PLAUSIBLE_STD std.
        """
        return np.asarray(self.plausible_low), np.asarray(self.plausible_high), self.plausible_source

    def reshape(self, measurements: dict, method: str = DEFAULT_METHOD, **options):
        """A body from measurements (mm, kg): the same as ``jaxbody.reshape(model, measurements, ...)``.

        A convenience through the package's public API (the top level), the one
        way the model layer reaches the online stage; see
        :func:`jaxbody.online.reshape.reshape` for the options.
        """
        import jaxbody  # the public API, not a stage: the model layer imports nothing of jaxbody.online

        return jaxbody.reshape(self, measurements, method, **options)


def assemble(*, methods: dict[str, MethodMaps], template, definition: MeasurementDefinition, feature_mean,
             feature_std, residual_modes, local_fields, **stored) -> BodyModel:
    """A :class:`BodyModel` from what a model file stores, with what is derived from it built once.

    ``stored``: every other field of :class:`BodyModel` (measure_bases, imputer, plausible_*, ...).
    """
    faces = np.ascontiguousarray(np.asarray(definition.volume_faces, np.int32))
    incident = device_array(incident_corners(faces, definition.n_vertices))
    spaces = {name: build_exact_space(maps, residual_modes, template, feature_mean, feature_std, definition, incident,
                                      local_fields) for name, maps in methods.items()}
    return BodyModel(methods=methods, template=template, definition=definition, feature_mean=feature_mean,
                     feature_std=feature_std, residual_modes=residual_modes, local_fields=local_fields,
                     exact_spaces=spaces, **stored)
